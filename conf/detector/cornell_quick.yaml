# @package _global_
# The quick tier on real Cornell (docs/results.md, "Real Cornell"): a U-Net from scratch (0.84M
# parameters, width 32, a strided stem: every level at half the 112-px input's resolution, 1.77 GFLOP
# a training view) predicting grasp maps (the middle half of each rectangle's opening as grasp pixels),
# every training image in 8 rotations (45-degree steps) with black borders (as the rotated crops
# themselves have), BCE on quality and masked MSE on angle and width,
# decoded as _cornell.yaml says (mirror averaging, peaks ranked by the raw quality, the angle vote, jaws h =
# the labels' median h / w times w); Adam with a cosine schedule over 9 epochs. Label-free, image-wise 5-fold:
# 87.6 % last-5, 89.2 % at the last epoch, top-5 91.4 %, GT-centred 71.1 %; one fixed grasp 8.3 / 40.7 %;
# object-wise 86.3 % last-5, 87.3 % final (floor 8.6 %). Its budget is 15 minutes of training on a 2-core
# AVX2 CPU: this Xeon capped to AVX2 (fp32) ran fold 0 in 12 min 29 s; a real 2-core AMD EPYC (AVX2 only,
# half that convolution peak) computed the same figures in 31 min 53 s, and there model.net.channels=24
# took 18 min (docs/results.md, "On a real AVX2-only CPU"). experiment=cornell_quick gives it Cornell's data
# settings. Measured with:
#   python -m src.train -m experiment=cornell_quick data.root=<Cornell crops> depth=none \
#       data.split=image,object data.fold=0,1,2,3,4
defaults:
  - _cornell
  - override /model/net: unet
  - _self_
detector_name: cornell_quick
model:
  net:
    channels: 32
    stem_stride: 2      # on fold 0: 0.805 after 9 epochs, as fast per epoch as stride 1 (0.734 after 3) in 40 % of the time
