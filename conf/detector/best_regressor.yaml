# @package _global_
# The best regressor of experiment=grasp_assignment on the synthetic set (docs/families.md, "Many grasps, no labels"): the
# paper's regressor with a 4x4 spatial pool (Lite0 pools globally, which throws away where things are)
# and (sin 2t, cos 2t). Measured there (label-free, 2 seeds): sincos2 +10.1 pp over sincos; nearest
# assignment -0.6 pp against random; 5 hypotheses -6.7 pp in top-1 (their top-5 reaches 41%), so one
# hypothesis and the paper's random assignment stay.
defaults:
  - paper_regressor
  - _self_
detector_name: best_regressor
backbone:
  pool: spatial
  pool_size: 4
model:
  angle: sincos2
  assign: random
  head:
    hypotheses: 1
