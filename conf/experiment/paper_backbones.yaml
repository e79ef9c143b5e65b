# @package _global_
# Table II: the paper's pipeline with each frozen ImageNet backbone, over 5 seeds (3 x 5 = 15 jobs).
#   python -m src.train -m experiment=paper_backbones data=cornell
defaults:
  - paper
  - _self_

experiment_name: paper_backbones
hydra:
  sweeper:
    params:
      backbone: alexnet,vgg19_bn,resnet50
      seed: 0,1,2,3,4
