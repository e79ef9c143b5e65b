# @package _global_
# GR-ConvNet (Kumra et al., IROS 2020), RGB-D, trained from scratch with continuous rotations and zooms.
defaults:
  - override /model: dense
  - override /model/net: grconvnet
  - override /depth: rgbd4
  - override /augmentation: random
detector_name: grconvnet
data:
  batch_size: 32
  batches_per_epoch: 20
view:
  input_size: 128
trainer:
  max_epochs: 20
optimizer:
  lr: 2.0e-3
