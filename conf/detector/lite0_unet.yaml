# @package _global_
# The dense family over a pretrained encoder: a U-Net decoder on frozen EfficientNet-Lite0's multi-scale
# features (strides 2..16), trained online with continuous rotations and zooms.
defaults:
  - override /model: dense
  - override /model/net: encoder_unet
  - override /backbone: efficientnet_lite0
  - override /depth: blue
  - override /augmentation: random
detector_name: lite0_unet
data:
  batch_size: 32
  batches_per_epoch: 20
view:
  input_size: 160
trainer:
  max_epochs: 20
optimizer:
  lr: 2.0e-3
