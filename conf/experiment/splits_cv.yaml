# @package _global_
# 5-fold cross-validation of the paper's pipeline for each split kind: every image is validated
# exactly once. The folds are the replicates here (the report pools data.fold like seeds, one row
# per split), so the seed is fixed: 3 splits x 5 folds = 15 jobs. Add `seed=0,1,2` for repeated CV.
#   python -m src.train -m experiment=splits_cv data=cornell
defaults:
  - paper
  - _self_

experiment_name: splits_cv
data:
  folds: 5
view:
  crop_center: image   # label-free (no label places the crop); the report adds each checkpoint's GT-centred score
hydra:
  sweeper:
    params:
      data.split: sequential,image,object
      data.fold: 0,1,2,3,4
      seed: 0
