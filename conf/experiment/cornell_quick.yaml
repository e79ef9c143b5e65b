# @package _global_
# Real Cornell, the quick tier (detector=cornell_quick: 15 minutes of training on a 2-core AVX2 CPU),
# label-free: the crop is the image's centre, crop_size 224 (the whole of a 224 crop; the centre of a
# 640 x 480 frame), and the run is scored with the GT-centred crop too. Image-wise 5-fold split, fold 0;
# sweep data.split=image,object data.fold=0,1,2,3,4 for the field's protocol (docs/results.md,
# "Real Cornell"). On crops that carry depth in the blue channel ("RGD", as the public Faster-RCNN-style
# preprocessing stores them) add depth=none; on Cornell's own frames depth=blue makes the same input.
#   python -m src.train experiment=cornell_quick data.root=<your Cornell root> [depth=none]
defaults:
  - override /data: cornell
  - override /detector: cornell_quick

experiment_name: cornell_quick
data:
  split: image
  folds: 5
  fold: 0
view:
  crop_size: 224
  crop_center: image
