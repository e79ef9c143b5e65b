# @package _global_
# The full tier on real Cornell (docs/results.md, "Real Cornell"): four of the quick tier's networks
# (detector=cornell_quick: the U-Net from scratch of width 24, its views, Gaussian maps, loss, 9 epochs and
# decoding) trained side by side, each from its own initial weights, on the same batches, each on its own
# loss, and decoded as one: their raw maps averaged (model.net.members; 4 x 0.47M parameters), as
# `src.evaluate ensemble=` averages separate trainings. Its budget is 60 minutes of training on a 2-core AVX2
# CPU: four times the quick tier's step (a run of the quick tier takes 8.3-8.7 min on a 2-core AMD EPYC Zen 2,
# fp32, 10.6-11.0 on a Zen 3, 18-20.5 on a Zen 1, where neither tier fits its budget; this one 29.8 on the Zen 2).
# Why: two separate trainings of the quick tier averaged score 90.6 % image-wise (label-free, last checkpoints)
# against 89.2 and 89.3 alone, object-wise 88.5 against 88.3 and 87.3 (docs/results.md, "Two runs averaged");
# the former full tier (frozen ImageNet Lite0 with a U-Net decoder, now detector=cornell_lite0) scored 87.7 %
# last-5 and 90.0 % final image-wise, no more than one quick network, and takes 92 min on a Zen 1.
# Everything else is the quick tier's, so since the quick tier took the ranking loss (model.loss_weights.rank) each
# member trains with it too; the figures below were measured before it and not again (25-30 min a fold on a Zen 5).
# Measured, label-free, image-wise 5-fold, one run each, fp32 (folds 0-3 on a 2-core AMD EPYC Zen 2, fold 4 on a
# 2-core Zen 5 with backbone_autocast=off): last-5 88.3 +- 2.0 %, final 89.6 +- 1.9, top-5 94.7, GT-centred 89.5
# (floors 8.3 / 40.6), against the quick tier's 87.6 / 89.2 / 95.0 / 89.3: +0.7 last-5 (+1.7 over folds 0-3, -3.2 on
# fold 4); the 20 members alone 87.7 +- 1.6 % at the last epoch (src.evaluate ... member=k); 29.8 min a run alone on
# the Zen 2, 25.0 on the Zen 5, 2.4 GB peak memory. Object-wise 5-fold on the Zen 5 (fp32): last-5 87.7 +- 4.6 %,
# final 89.1 +- 4.2, top-5 95.0, GT-centred 88.3 (floors 8.6 / 40.2), against the quick tier's 87.3 / 88.3 / 93.7 /
# 88.3, 23.5-27.4 min a run (docs/results.md, "Real Cornell"). With batches of their own (model.net.member_batches=own
# data.batch_size=128: each member its own 32 views of each batch, as separate runs draw them), image-wise 5-fold on the
# Zen 5 (fp32, one run a fold): last-5 88.1 +- 1.9 %, final 89.2 +- 1.3, top-5 93.9, GT-centred 89.2, its 20 members
# alone 87.7 +- 2.9: level with shared batches (-0.2 last-5, -0.5 final; fold by fold -0.9, -1.3, -0.6, -2.3, +4.1),
# so the tier keeps them shared (and the step that makes 32 views, not 128). With:
#   python -m src.train -m experiment=cornell_full data.root=<Cornell crops> depth=none \
#       data.split=image,object data.fold=0,1,2,3,4
defaults:
  - cornell_quick
  - _self_
detector_name: cornell_full
model:
  net:
    members: 4
