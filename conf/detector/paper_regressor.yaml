# @package _global_
# The paper's regressor: a frozen ImageNet backbone (EfficientNet-Lite0 here, whose weights install
# offline), the 512-512-6 Tanh head, one rectangle, a random positive each step, (sin t, cos t), depth in
# blue, the feature cache; 8 rotations so that the cache holds 8 views per image.
defaults:
  - override /model: regressor
  - override /backbone: efficientnet_lite0
  - override /depth: blue
  - override /augmentation: rotate
detector_name: paper_regressor
model:
  angle: sincos
  assign: random
  head:
    hypotheses: 1
data:
  batch_size: 128
  batches_per_epoch: 100
view:
  input_size: 224
trainer:
  max_epochs: 10
