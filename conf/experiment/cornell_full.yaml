# @package _global_
# Real Cornell, the full tier (detector=cornell_full: 60 minutes of training on a 2-core AVX2 CPU); the
# data settings of experiment=cornell_quick (label-free 224 crop at the image centre, image-wise 5-fold,
# fold 0).
#   python -m src.train experiment=cornell_full data.root=<your Cornell root> [depth=none]
defaults:
  - cornell_quick
  - override /detector: cornell_full
  - _self_

experiment_name: cornell_full
