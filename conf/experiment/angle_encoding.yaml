# @package _global_
# The paper's angle target (sin t, cos t) against (sin 2t, cos 2t), which is continuous over the
# half turn a parallel-jaw grasp is symmetric under: 2 x 5 seeds = 10 jobs.
#   python -m src.train -m experiment=angle_encoding data=cornell
defaults:
  - paper
  - _self_

experiment_name: angle_encoding
view:
  crop_center: image   # label-free (no label places the crop); the report adds each checkpoint's GT-centred score
hydra:
  sweeper:
    params:
      model.angle: sincos,sincos2
      seed: 0,1,2,3,4
