# @package _global_
# The README's first command: the whole main job on the embedded default, in minutes on a laptop CPU.
# The paper's pipeline (frozen backbone, depth in blue, Eq. 6 normalisation, 512-512-6 Tanh head, Adam,
# batches of 128) on the synthetic set with EfficientNet-Lite0 and its offline ImageNet weights. Two
# changes keep it short: the 8 rotations instead of all 48 rotation x zoom variants (8 cached views per
# image to compute, not 48), and 10 epochs instead of 25.
defaults:
  - override /data: synthetic
  - override /backbone: efficientnet_lite0
  - override /augmentation: rotate

experiment_name: quickstart
trainer:
  max_epochs: 10
