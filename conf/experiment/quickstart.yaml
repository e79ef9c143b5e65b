# @package _global_
# The README's first command: a label-free grasp detector trained on the embedded default (the synthetic
# set in Cornell's format, generated on first use). Its recipe is the one that scores best on real Cornell
# within the quick budget on a 2-core AVX2 CPU (detector=cornell_quick, docs/results.md, "Real Cornell": 86.5 %
# label-free, image-wise 5-fold, at width 24): a U-Net from scratch predicting grasp quality, angle and width maps on 112-px RGD
# views (depth in blue, as the real crops store it), 8 rotations, the crop placed by no label (the image
# centre; 400 px of the 640 x 480 synthetic frames, where the objects stand, so that a rectangle is as large
# against the crop as on the real 224 crops), 5 epochs of 4,576 views.
# The recipe it replaced, chosen on the synthetic set, is `detector=unet` (RGB-D at 128 px, continuous
# rotations and zooms; 58.6 % label-free on the same real folds).
defaults:
  - override /data: synthetic
  - override /detector: cornell_quick

experiment_name: quickstart
view:
  crop_center: image     # 400 px: data=synthetic's view (conf/view/synthetic.yaml)
trainer:
  max_epochs: 5
