# @package _global_
# The quick tier on real Cornell (docs/results.md, "Real Cornell"): a U-Net from scratch (0.47M
# parameters, width 24, a strided stem: every level at half the 112-px input's resolution, 1.00 GFLOP
# a training view) predicting grasp maps (the middle half of each rectangle's opening as grasp pixels),
# every training image in 8 rotations (45-degree steps) with black borders (as the rotated crops
# themselves have), BCE on quality and masked MSE on angle and width,
# decoded as _cornell.yaml says (mirror averaging, peaks ranked by the raw quality, the angle vote, jaws h =
# the labels' median h / w times w); Adam with a cosine schedule over 9 epochs. Its budget is 15 minutes of
# training on a 2-core AVX2 CPU: on a 2-core AMD EPYC (Zen 3, AVX2 only, fp32) a run took 10.6-11.0 min.
# Label-free, image-wise 5-fold: 86.5 % last-5, 87.3 % at the last epoch, top-5 90.7 %, GT-centred 73.6 %;
# one fixed grasp 8.3 / 40.6 %; object-wise 86.9 % last-5, 87.3 % final (floor 8.6 %). Width 32 (model.net.channels=32, the tier until the width was measured on
# real AVX2 CPUs) scores 87.6 % last-5 and 89.2 % final, and takes 17 min on that EPYC (32 min on a Zen 1)
# (docs/results.md, "On a real AVX2-only CPU"). experiment=cornell_quick gives it Cornell's data settings.
# The minutes width 24 leaves on that EPYC, measured: trainer.max_epochs=11 gave 87.1 % last-5 over the same five
# folds (+0.6, within their noise) and view.input_size=128 86.4 % on fold 0 (-0.8); neither adopted.
# Measured with:
#   python -m src.train -m experiment=cornell_quick data.root=<Cornell crops> depth=none \
#       data.split=image,object data.fold=0,1,2,3,4
defaults:
  - _cornell
  - override /model/net: unet
  - _self_
detector_name: cornell_quick
model:
  net:
    channels: 24        # 0.56 of width 32's FLOPs, 0.62 of its time on a 2-core Zen 3 EPYC; 1.1 points lower last-5 over the 5 image-wise folds
    stem_stride: 2      # on fold 0: 0.805 after 9 epochs, as fast per epoch as stride 1 (0.734 after 3) in 40 % of the time
