# @package _global_
# The small U-Net of the dense family (three stride levels, skip connections), RGB-D, from scratch.
defaults:
  - grconvnet
  - override /backbone: unet
  - _self_
detector_name: unet
backbone:
  channels: 16
