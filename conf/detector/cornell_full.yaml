# @package _global_
# The full tier on real Cornell (docs/results.md, "Real Cornell"): the quick tier's views, maps, loss and
# decoding (_cornell.yaml) with a U-Net decoder on frozen ImageNet EfficientNet-Lite0 features instead of
# the U-Net from scratch: 4.22M parameters, 0.85M of them trained. On image-wise folds 0 and 1 it scored
# 87.5 and 88.2 % (label-free, last-5; fold 0 trained before decode.angle_sigma, 89.8 % re-decoded with it),
# where the quick tier scored 86.7 and 86.6, and it keeps more of its accuracy with the GT-centred crop
# (87.5 / 79.5 %, against 63 % for the U-Net from scratch on fold 0). An epoch takes 3.6 times the quick
# tier's here (bf16; epochs of 103-132 s alone on the README's Xeon); with the AVX2 cap in fp32,
# `python -m src.bench step` measures 11.5 views/s against the quick tier's 53.2: 9 x 4,576 views are
# 60 min of training steps, the 60-minute budget.
# The earlier full tier (the quick tier's U-Net with 36 epochs: 85.8 % on fold 0) is
# `detector=cornell_quick trainer.max_epochs=36`. Measured with:
#   python -m src.train experiment=cornell_full data.root=<Cornell crops> depth=none data.fold=0|1
defaults:
  - _cornell
  - override /model/net: encoder_unet
  - override /backbone: efficientnet_lite0
  - _self_
detector_name: cornell_full
