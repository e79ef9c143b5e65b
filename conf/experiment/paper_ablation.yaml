# @package _global_
# The paper's three improvements (depth in the blue channel, Eq. 6 output normalisation, rotation
# and zoom augmentation), the full grid: 2 x 2 x 4 configurations x 5 seeds = 80 jobs.
#   python -m src.train -m experiment=paper_ablation data=cornell
# The report derives from the grid: the full pipeline (blue, norm, rotate_zoom) against the baseline
# without the improvements (none, no norm, no augmentation), the paper's claimed +4.3 points, and
# each improvement removed on its own (depth=none, model.output_norm=false, augmentation=none|rotate|zoom).
# A sub-grid is a command-line override away, e.g. `augmentation=rotate_zoom,none`.
defaults:
  - paper
  - _self_

experiment_name: paper_ablation
hydra:
  sweeper:
    params:
      depth: blue,none
      model.output_norm: true,false
      augmentation: rotate_zoom,rotate,zoom,none
      seed: 0,1,2,3,4
