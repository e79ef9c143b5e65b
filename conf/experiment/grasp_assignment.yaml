# @package _global_
# Many valid grasps: which positive does the regressor train against, and do K hypotheses help?
# On the paper's protocol (experiment=paper) with the label-free image-centred crop:
#   model.assign            random (the paper: a random positive each step) | nearest (the one nearest the prediction)
#   model.head.hypotheses   1 (the paper's head) | 5 (winner-takes-all with confidences; also val/acc_top5)
#   model.angle             sincos (the paper) | sincos2
# 2 x 2 x 2 x 3 seeds = 24 jobs; every job also scores its checkpoint with the GT-centred crop
# (val_gt/*), so the report shows both protocols. EfficientNet-Lite0 (ImageNet weights that install
# offline) with a 4x4 spatial pool stands in for AlexNet, whose weights need a download:
#   python -m src.train -m experiment=grasp_assignment [data=cornell] [backbone=alexnet backbone.pool=native]
# To train under the GT-centred protocol as well, add view.crop_center=image,gt.
defaults:
  - paper
  - override /backbone: efficientnet_lite0
  - _self_

experiment_name: grasp_assignment
backbone:
  pool: spatial
  pool_size: 4
view:
  crop_center: image   # label-free
hydra:
  sweeper:
    params:
      model.assign: random,nearest
      model.head.hypotheses: 1,5
      model.angle: sincos,sincos2
      seed: 0,1,2
