# @package _global_
# Where does depth go? The paper replaces the blue channel (and reports +5-6 points over RGB);
# this compares blue, red, green, none (RGB only), only (depth in all three channels) and rgbd4
# (a fourth input channel; the first convolution widened): 6 x 5 seeds = 30 jobs.
#   python -m src.train -m experiment=depth_placement data=cornell
defaults:
  - paper
  - _self_

experiment_name: depth_placement
view:
  crop_center: image   # label-free (no label places the crop); the report adds each checkpoint's GT-centred score
hydra:
  sweeper:
    params:
      depth: blue,red,green,none,only,rgbd4
      seed: 0,1,2,3,4
