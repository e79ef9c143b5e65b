# @package _global_
# The two model families side by side, on one split, one set of seeds and one rectangle metric, with the
# label-free image-centred crop (every job also scores its checkpoint with the GT-centred crop):
#   detector=paper_regressor   the paper's regressor (frozen Lite0, 512-512-6 Tanh head, one rectangle)
#   detector=best_regressor    the best regressor of experiment=grasp_assignment
#   detector=lite0_unet        the dense family: a U-Net decoder on frozen EfficientNet-Lite0
#   detector=grconvnet         the dense family: GR-ConvNet from scratch, RGB-D
#   detector=unet              the dense family: a small U-Net from scratch, RGB-D
# Each recipe (conf/detector/) brings its own training budget; the report puts top-1 and top-5, the
# fixed-grasp floor, parameters, training time and batch-1 latency side by side. 5 x 3 seeds = 15 jobs.
#   python -m src.train -m experiment=grasp_families [data=cornell]
defaults:
  - _self_

experiment_name: grasp_families
view:
  crop_center: image   # label-free
hydra:
  sweeper:
    params:
      detector: paper_regressor,best_regressor,lite0_unet,grconvnet,unet
      seed: 0,1,2
