# @package _global_
# How much does the literature's crop help? view.crop_center=gt centres the crop on the mean
# of the ground-truth centres, so the labels leak into the input (optimistic); image centres it
# on the image, which needs no labels (what a robot has).
# Both pipelines are covered by sweeping `angle` with the crop: the improved pipeline
# (experiment=improved) is the paper's with model.angle=sincos2, so
#   model.angle=sincos  -> the paper's pipeline,   model.angle=sincos2 -> the improved pipeline,
# 2 pipelines x 2 crops x 5 seeds = 20 jobs.
#   python -m src.train -m experiment=crop_protocol data=cornell
# `view.crop_center=gt,image,depth` adds the label-free centre found from depth (src/data/centers.py).
defaults:
  - paper
  - _self_

experiment_name: crop_protocol
hydra:
  sweeper:
    params:
      model.angle: sincos,sincos2
      view.crop_center: gt,image
      seed: 0,1,2,3,4
