# @package _global_
# The small U-Net of the dense family (three stride levels, skip connections), RGB-D, from scratch.
defaults:
  - grconvnet
  - override /model/net: unet
  - _self_
detector_name: unet
model:
  net:
    channels: 16
