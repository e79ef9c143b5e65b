# @package _global_
# Why is the paper's ResNet50 so weak (52.8-56.9%) next to VGG19-BN (78.9-86.7%)? Two suspects:
#   backbone.bn: eval (statistics frozen) | train (BatchNorm statistics drift with the grasp data)
#   backbone.pool: native (ResNet: global average pool, 2048 features that keep no *where*;
#                  VGG: 7x7 grid) | spatial (adaptive average pool to pool_size x pool_size = 4x4)
# 2 backbones x 2 x 2 x 5 seeds = 40 jobs. bn=train disables the feature cache (cache=auto).
#   python -m src.train -m experiment=resnet_gap data=cornell
defaults:
  - paper
  - _self_

experiment_name: resnet_gap
view:
  crop_center: image   # label-free (no label places the crop); the report adds each checkpoint's GT-centred score
backbone:
  pool_size: 4
hydra:
  sweeper:
    params:
      backbone: resnet50,vgg19_bn
      backbone.bn: eval,train
      backbone.pool: native,spatial
      seed: 0,1,2,3,4
