# @package _global_
# The README's first command: a label-free grasp detector trained on the embedded default (the synthetic
# set in Cornell's format, generated on first use). Its recipe is the one that scores best on real Cornell
# within the quick budget on a 2-core AVX2 CPU (detector=cornell_quick, docs/results.md, "Real Cornell": 86.5 %
# label-free, image-wise 5-fold, at width 24 with the box target, which this experiment keeps, decoded with flip then; 87.6 % with the tier's
# Gaussian one and rot4): a U-Net from scratch predicting grasp quality, angle and width maps on 112-px RGD
# views (depth in blue, as the real crops store it), 8 rotations, the crop placed by no label (the image
# centre; 400 px of the 640 x 480 synthetic frames, where the objects stand, so that a rectangle is as large
# against the crop as on the real 224 crops), 2 epochs of 4,576 views at twice the recipe's learning rate.
# The schedule (issue #18: 3 minutes on a 2-core AVX2 CPU), chosen on 885 held-out images of a second set
# (python -m src.evaluate ckpt=<run>/checkpoints/last.ckpt data=synthetic data.source_options.seed=1 split=all):
# 0.759 label-free, against 0.766 for 5 epochs at lr 1e-3 (6 min 15 s), 0.751 for 3 and 0.747 for 2 at
# lr 1e-3, 0.716 for 2 at 3e-3; 3 min 1-9 s on a 2-core AMD EPYC Zen 3 (fp32), generation included
# (docs/results.md, "The quickstart, measured"). With the output heads as one convolution and the batches made
# ahead in a thread (a later session): 0.763 held out, 2 min 47 s on a 2-core AMD EPYC Zen 2, generation included.
# Each view decoded as the mean of its four quarter turns, as the tier now decodes (decode.tta=rot4, inherited; the
# same training): 0.775 held out (0.708 on the 89 validation images), 2 min 46 s on that Zen 2.
# The tier's Gaussian quality target and its ranking loss are left out: at 2 epochs each scores lower (0.720 and 0.715
# held out), see model: below.
# The recipe it replaced, chosen on the synthetic set, is `detector=unet` (RGB-D at 128 px, continuous
# rotations and zooms; 58.6 % label-free on the same real folds).
defaults:
  - override /data: synthetic
  - override /detector: cornell_quick

experiment_name: quickstart
view:
  crop_center: image     # 400 px: data=synthetic's view (conf/view/synthetic.yaml)
model:
  # the box quality target the tier had, not its Gaussian one: at this 2-epoch budget the Gaussian target (decoded
  # with sigma 1) scored 0.720 on the 885 held-out images (one fixed grasp 0.071) against the box's 0.759; on real
  # Cornell fold 0 its first two epochs decoded with sigma 1 scored 0.531 / 0.734, with sigma 4 0.734 / 0.789
  # (the same Gaussian checkpoint decoded with sigma 4: 0.736 held out, still below the box's 0.759)
  quality_shape: box
  loss_weights:
    # without the tier's ranking loss: at this budget, with the box target, it scored 0.715 on the 885 held-out images
    # (val/acc 0.596) against 0.756 (0.697) without it, on a 2-core AMD EPYC Zen 5, fp32 (model.backbone_autocast=off)
    rank: 0.0
  decode:
    sigma: 4.0
    mask_no_data: false
trainer:
  max_epochs: 2
optimizer:
  lr: 2.0e-3             # the cosine schedule over 2 epochs: 0.759 held out, against 0.747 at the recipe's 1e-3
