# @package _global_
# The quick tier on real Cornell (docs/results.md, "Real Cornell"): a U-Net from scratch (0.47M
# parameters, width 24, a strided stem: every level at half the 112-px input's resolution, 1.00 GFLOP
# a training view) predicting grasp maps (a Gaussian quality peak at each rectangle's centre over the middle
# half of its opening), every training image in 8 rotations (45-degree steps) with black borders (as the
# rotated crops themselves have), BCE on quality and masked MSE on angle and width,
# decoded as _cornell.yaml says (peaks ranked by the raw quality, the angle vote, jaws h = the labels' median
# h / w times w) but with the four quarter turns of each view averaged instead of its mirror image, the peaks
# found on the quality map smoothed by 1 px and no quality on black borders; beside BCE a ranking loss (the
# quality map as one softmax over the view's pixels against the target's distribution, weight 0.1); Adam with a
# cosine schedule over 9 epochs.
# As it stands, label-free, image-wise 5-fold, on a 2-core AMD EPYC Zen 5 (fp32, model.backbone_autocast=off; one
# fixed grasp 8.3 %): 91.6 % last-5, 91.8 % at the last epoch, top-5 96.4 %, GT-centred 92.0 % (floor 40.7 %),
# 6.0-6.7 min a run; object-wise 90.3 % last-5, 90.6 % final, top-5 95.4 %, GT-centred 91.6 % (floor 8.6 / 40.2 %).
# Without the ranking loss, the same seeds on that CPU: 88.4 / 90.0 / 94.8 / 89.5 (docs/results.md, "Real Cornell").
# Its budget is 15 minutes of training on a 2-core AVX2 CPU: a run took 10.6-11.0 min on a 2-core AMD EPYC Zen 3 (box target; the same step) and 11.8-15.7 on a
# Zen 2 (AVX2 only, fp32); 8.3-8.7 min on that Zen 2 on a faster day, with the step's fixes (docs/results.md, "Where a
# training step goes").
# Before the ranking loss, label-free, image-wise 5-fold on a 2-core Zen 2 (AVX2 only, fp32; each view decoded as the
# mean of its four quarter turns, decode.tta=rot4): 87.6 % last-5, 89.2 % at the last epoch, top-5 95.0 %, GT-centred 89.3 %; one fixed grasp
# 8.3 / 40.7 %; object-wise 87.3 % last-5, 88.3 % final (floor 8.6 %). The same image-wise trainings decoded with
# the mirror image (decode.tta=flip, the tier before): 85.9 % last-5,
# 86.8 final, top-5 92.8, GT-centred 86.2; the first run of that tier: 86.9 % last-5, 89.2 final, top-5 94.5,
# GT-centred 87.1, so a 5-fold mean moves by about a point last-5 between runs.
# With the box quality target it replaced (model.quality_shape=box model.decode.sigma=4
# model.decode.mask_no_data=false, decoded with model.decode.tta=flip): 86.5 % last-5, 87.3 % final, top-5 90.7 %, GT-centred 73.6 %, object-wise 86.9 %
# last-5 and 87.3 final (the Gaussian target object-wise, 5 folds: 85.2 % last-5, 86.1 final, top-5 93.7, GT-centred
# 88.7; over the ten runs top-1 is level with the box, and the Gaussian is kept for top-5 and the GT-centred crop).
# Width 32 (model.net.channels=32, the tier until the width was measured on real AVX2 CPUs; box target, flip) scores
# 87.6 % last-5 and 89.2 % final (5 folds, bf16 on the README's Xeon), and takes 17 min on that Zen 3 (32 min on a Zen 1)
# (docs/results.md, "On a real AVX2-only CPU"). experiment=cornell_quick gives it Cornell's data settings.
# The minutes width 24 leaves on the Zen 3, measured (box target): trainer.max_epochs=11 gave 87.1 % last-5 over
# the same five folds (+0.6, within their noise) and view.input_size=128 86.4 % on fold 0 (-0.8); neither adopted.
# With the Gaussian target and rot4, paired on a 2-core Zen 5 (fp32, the same seeds; label-free, image-wise 5-fold,
# floor 8.3 %): trainer.max_epochs=12 gave 89.3 % last-5 but 89.6 final against 9 epochs' 88.4 / 90.0 (the final
# lower on four folds of five); not adopted.
# Measured with:
#   python -m src.train -m experiment=cornell_quick data.root=<Cornell crops> depth=none \
#       data.split=image,object data.fold=0,1,2,3,4
defaults:
  - _cornell
  - override /model/net: unet
  - _self_
detector_name: cornell_quick
model:
  # the quality target: a Gaussian at each rectangle's centre (the box's edge at one std), decoded from the quality
  # map smoothed by 1 px, not 4. Over the 5 image-wise folds (label-free, one run each, 2-core Zen 2 EPYC, fp32):
  # last-5 86.9 % against the box target's 86.5, final 89.2 against 87.3 (four folds up), top-5 94.5 against 90.7
  # (every fold up); decode.sigma=1 chosen on fold 0's last checkpoint (0.922 against 0.891 at 2 and 0.867 at 4)
  quality_shape: gaussian
  loss_weights:
    # the pixel-ranking loss: the quality logits as one softmax over the view's pixels, KL against the target's
    # distribution, beside BCE (src.models.dense.rank_loss). Weight 0.1 set before any run, not tuned. Paired with the
    # tier without it (the same seeds; label-free, image-wise 5-fold, 2-core Zen 5, fp32, floor 8.3 %): last-5 91.6 %
    # against 88.4 (every fold up), final 91.8 against 90.0, top-5 96.4 against 94.8; 21 of the 25 last-5 validations up
    rank: 0.1
  decode:
    sigma: 1.0
    # no grasp quality where the view holds no data (black borders): label-free the same on each of the five
    # folds' last checkpoints; with the GT-centred crop 87.1 % against 50.4 without (docs/results.md, "Real Cornell")
    mask_no_data: true
    # the view's four quarter turns averaged (4 forwards), not the view and its mirror image (_cornell.yaml's flip, 2):
    # the same five image-wise trainings (the same losses, epoch by epoch) validated with rot4 give last-5 87.6 %
    # against 85.9 (18 of the 25 last-5 validations up, 7 down), final 89.2 against 86.8, top-5 95.0 against 92.8;
    # the five object-wise ones 87.3 against 85.3 (19 up, 5 down, 1 level); on
    # 20 last checkpoints decoded again (both runs, both splits) 88.5 against 87.1, the 10 object-wise ones 87.8
    # against 86.1 (label-free; floor 8.3 / 8.6 %; docs/results.md, "Real Cornell"); runs 8.3-8.7 min (8.3-8.9 with flip)
    tta: rot4
  net:
    channels: 24        # 0.56 of width 32's FLOPs, 0.62 of its time on a 2-core Zen 3 EPYC; 1.1 points lower last-5 over the 5 image-wise folds (box target at both widths)
    stem_stride: 2      # on fold 0: 0.805 after 9 epochs, as fast per epoch as stride 1 (0.734 after 3) in a quarter to a third of the time
