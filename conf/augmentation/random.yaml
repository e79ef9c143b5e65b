# GG-CNN-style continuous sampling: angle ~ U[0, 360), zoom ~ U[zoom_range]
defaults: [_base, _self_]
name: random
zoom_range: [0.5, 1.0]
