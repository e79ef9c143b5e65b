# @package _global_
# The full tier on real Cornell: detector=cornell_quick's network and views with four times its training
# (the 60-minute budget of a 2-core AVX2 CPU; docs/results.md, "Real Cornell").
defaults:
  - cornell_quick
  - _self_
detector_name: cornell_full
trainer:
  max_epochs: 36
