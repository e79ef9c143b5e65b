# @package _global_
# The recommended configuration: the paper's pipeline (experiment=paper) with one change,
#   angle: sincos2   (sin 2t, cos 2t) instead of (sin t, cos t). With t in [-90, 90) the paper's
#                    cos t is never negative and two nearly identical grasps near +-90 degrees get
#                    opposite sin t, so the regression target jumps where the grasp does not; the
#                    doubled angle is continuous over the half turn (experiment=angle_encoding).
# Kept as in the paper, on purpose:
#   backbone alexnet, pool native: AlexNet's features already keep a 6x6 grid, so pooling gains
#     nothing. With a ResNet-style backbone (global pooling) add
#     `backbone.pool=spatial backbone.pool_size=4`, which keeps where things are
#     (experiment=resnet_gap measures it).
#   view.crop_center gt: the literature's protocol, so that this row stands beside the paper's;
#     experiment=crop_protocol gives both pipelines with the label-free image-centred crop.
# Measured against the other changes of the multi-grasp issue, on the synthetic set (2 seeds, label-free,
# Lite0 4x4, 8 rotations, 6 epochs; docs/families.md, "Many grasps, no labels"):
#   python -m src.train -m experiment=grasp_assignment augmentation=rotate trainer.max_epochs=6 seed=0,1
#   angle sincos2 - sincos: +10.1 +- 4.8 pp (random assignment), +7.3 +- 0.8 pp (nearest)
#   model.assign nearest - random: -0.6 +- 2.4 pp (sincos2; +4.5 pp when the same checkpoints are scored
#     with the GT-centred crop, not significant over two seeds)
#   model.head.hypotheses 5 - 1: -6.7 +- 1.6 pp in top-1 (top-5: 41 %)
# so the best combination is this one: the paper's with model.angle=sincos2, one hypothesis, random assignment.
# 5 seeds = 5 jobs; the report puts its row beside the paper's (Table II, AlexNet).
#   python -m src.train -m experiment=improved data=cornell
defaults:
  - paper
  - _self_

experiment_name: improved
model:
  angle: sincos2
hydra:
  sweeper:
    params:
      seed: 0,1,2,3,4
