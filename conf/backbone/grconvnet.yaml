# GR-ConvNet (Kumra et al., IROS 2020) for model=dense: trained from scratch; RGB-D with depth=rgbd4
defaults: [_base, _self_]
name: grconvnet
pretrained: false
freeze: false
channels: 32       # 32: about 1.9M parameters, as in the paper
dropout: 0.0
