# @package _global_
# The real-data benchmark (docs/results.md, "Real Cornell"): every detector recipe of both families,
# label-free (image-centre crop, 224 px: the whole of a 224 crop, the centre of a 640 x 480 frame), under
# the field's protocol: 5-fold cross-validation split image-wise and object-wise (z.txt). The report pools
# the folds (mean +- std) and puts each row's label-free top-1 / top-5 beside its GT-centred score, both
# fixed-grasp floors, parameters, wall time, and the field's published figures. 8 recipes x 2 splits x
# 5 folds = 80 jobs; narrow it on the command line (a value replaces the list below), e.g.
#   python -m src.train -m experiment=cornell_benchmark data.root=<Cornell crops> depth=none \
#       detector=cornell_quick,unet
defaults:
  - cornell_quick
  - _self_

experiment_name: cornell_benchmark
hydra:
  sweeper:
    params:
      detector: cornell_quick,cornell_full,cornell_lite0,unet,grconvnet,lite0_unet,best_regressor,paper_regressor
      data.split: image,object
      data.fold: 0,1,2,3,4
