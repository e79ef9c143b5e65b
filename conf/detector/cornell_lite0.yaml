# @package _global_
# The former full tier on real Cornell (now detector=cornell_full: four of the quick tier's networks
# trained side by side; docs/results.md, "Real Cornell"), kept for its measurements: _cornell.yaml's views, maps (the box quality
# target), loss and decoding (sigma 4), the quick tier's before its Gaussian target, with a U-Net decoder on frozen ImageNet EfficientNet-Lite0 features instead of
# the U-Net from scratch: 4.22M parameters, 0.85M of them trained. Image-wise 5-fold, label-free: 87.7 % last-5
# as trained (fold 0 before decode.angle_sigma), 90.0 % at the last checkpoints decoded with decode.rank=raw,
# where the quick tier of the time (width 32, box target) scores 86.1 and 89.2; top-5 92.3; GT-centred 79.1 (that
# quick tier: 75.0); one fixed grasp 8.3 % label-free, 40.7 % GT-centred. Object-wise 5-fold, trained as it stands:
# 88.2 % last-5, 88.8 % final (that quick tier: 86.3, 87.3), floor 8.6 %. An epoch takes 3.6 times the width-32
# quick tier's (bf16; epochs of 103-132 s alone on the README's Xeon); on that Xeon with the AVX2 cap in fp32,
# `python -m src.bench step` measures 11.5 views/s against the quick tier's 53.2: 9 x 4,576 views are
# 60 min of training steps, the 60-minute budget.
# The earlier full tier (the quick tier's U-Net with 36 epochs: 85.8 % last-5 on fold 0 with the decoding of
# its time; its last checkpoint decoded as now: 90.6 %) was `detector=cornell_quick trainer.max_epochs=36` when the
# quick tier was width 32 with the box target, sigma 4 and flip (today's cornell_quick is not that recipe).
# Measured with:
#   python -m src.train -m experiment=cornell_full data.root=<Cornell crops> depth=none data.fold=0,1,2,3,4
# (as it was then; now experiment=cornell_full detector=cornell_lite0). On a 2-core AMD EPYC Zen 1 (AVX2 only, fp32)
# `python -m src.bench step` measured 4,271 ms a step: 92 minutes of training steps for 9 epochs, past the
# 60-minute budget (docs/results.md, "Where a training step goes")
defaults:
  - _cornell
  - override /model/net: encoder_unet
  - override /backbone: efficientnet_lite0
  - _self_
detector_name: cornell_lite0
