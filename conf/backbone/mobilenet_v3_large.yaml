# torchvision mobilenet_v3_large; pretrained=true loads ImageNet weights through torchvision's cache
name: mobilenet_v3_large
pretrained: true
freeze: true       # frozen, as in the paper
bn: eval           # eval: BatchNorm statistics fixed; train: they drift with the data (ablation)
pool: native       # native | spatial | global
pool_size: 4       # k for pool=spatial (k x k grid)
lr_mult: 0.1       # learning-rate multiplier for the backbone when freeze=false
