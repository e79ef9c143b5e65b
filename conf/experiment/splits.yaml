# @package _global_
# How much does the split matter? sequential (the paper's: images in id order, the last 10%
# validate), image (a seeded shuffle of images) and object (whole objects held out, z.txt ids;
# unseen objects): 3 x 5 seeds = 15 jobs. Cross-validation is experiment=splits_cv.
#   python -m src.train -m experiment=splits data=cornell
defaults:
  - paper
  - _self_

experiment_name: splits
view:
  crop_center: image   # label-free (no label places the crop); the report adds each checkpoint's GT-centred score
hydra:
  sweeper:
    params:
      data.split: sequential,image,object
      seed: 0,1,2,3,4
