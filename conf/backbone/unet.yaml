# A small U-Net for model=dense (three stride levels with skip connections), trained from scratch
defaults: [_base, _self_]
name: unet
pretrained: false
freeze: false
channels: 32       # 32: about 0.68M parameters
dropout: 0.0
stem_stride: 1     # 2: a strided first convolution, every level at half resolution (a quarter of the FLOPs)
