# @package _global_
# Is Eq. 6 output normalisation a gain in itself, or only the cure for a Tanh output that cannot
# reach pixel targets (x, y, w, h up to 224 against an output in (-1, 1))? The same on/off
# comparison with a linear (identity) output layer: 2 x 5 seeds = 10 jobs.
#   python -m src.train -m experiment=fair_ablation data=cornell
defaults:
  - paper
  - _self_

experiment_name: fair_ablation
view:
  crop_center: image   # label-free (no label places the crop); the report adds each checkpoint's GT-centred score
model:
  head:
    out_activation: identity
hydra:
  sweeper:
    params:
      model.output_norm: true,false
      seed: 0,1,2,3,4
