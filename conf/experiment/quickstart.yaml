# @package _global_
# The README's first command: the whole main job on the embedded default, in minutes on a laptop CPU.
# The paper's pipeline (frozen backbone, depth in blue, Eq. 6 normalisation, 512-512-6 Tanh head, Adam,
# batches of 128 x 100) on the synthetic set with EfficientNet-Lite0 and its offline ImageNet weights,
# with two changes that keep it short: the 8 rotations instead of all 48 rotation x zoom variants (8
# cached views per image to compute, not 48) and 10 epochs instead of 25; and two that the ablations
# recommend: a 4 x 4 spatial pooling of the features (Lite0 pools globally, which throws away where
# things are) and the (sin 2t, cos 2t) angle encoding.
defaults:
  - override /data: synthetic
  - override /backbone: efficientnet_lite0
  - override /augmentation: rotate

experiment_name: quickstart
angle: sincos2
backbone:
  pool: spatial
  pool_size: 4
trainer:
  max_epochs: 10
