# What every backbone has; conf/backbone/<name>.yaml extends it (defaults: [_base, _self_]) and sets `name`.
name: ???
pretrained: true   # ImageNet weights (torchvision's cache; efficientnet_lite0's install offline)
freeze: true       # frozen, as in the paper
bn: eval           # eval: BatchNorm statistics fixed; train: they drift with the data (ablation)
pool: native       # native | spatial | global
pool_size: 4       # k for pool=spatial (k x k grid)
lr_mult: 0.1       # learning-rate multiplier for the backbone when freeze=false
