# @package _global_
# The best regressor of experiment=grasp_assignment on the synthetic set (README "Many grasps"): the
# paper's regressor with a 4x4 spatial pool (Lite0 pools globally, which throws away where things are),
# (sin 2t, cos 2t), and the assignment and hypotheses that won there.
defaults:
  - paper_regressor
  - _self_
detector_name: best_regressor
angle: sincos2
backbone:
  pool: spatial
  pool_size: 4
model:
  assign: random
  head:
    hypotheses: 5
