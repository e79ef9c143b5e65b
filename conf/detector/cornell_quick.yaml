# @package _global_
# The quick tier on real Cornell (README "Results on real Cornell"): a U-Net from scratch (0.84M
# parameters, width 32) predicting grasp maps at 112 px, every training image in 8 rotations (45-degree
# steps) with black borders (as the rotated crops themselves have), BCE on quality and masked MSE on
# angle and width, the peak of the smoothed quality map, jaws h = w / 2; Adam with a cosine schedule.
# Its budget is 15 minutes of training on a 2-core AVX2 CPU; experiment=cornell_quick gives it
# Cornell's data settings. Measured (README) with:
#   python -m src.train -m experiment=cornell_quick data.root=<Cornell crops> depth=none \
#       data.split=image,object data.fold=0,1,2,3,4
defaults:
  - override /model: dense
  - override /backbone: unet
  - override /depth: blue
  - override /augmentation: rotate
  - override /scheduler: cosine
detector_name: cornell_quick
backbone:
  channels: 32
data:
  input_size: 112
  border: constant
  batch_size: 32
  batches_per_epoch: 143     # 4,576 views: about every training image of a 5-fold split in each rotation
model:
  decode:
    jaw_rule: ratio
    jaw_value: 0.5
trainer:
  max_epochs: 6
optimizer:
  lr: 1.0e-3
