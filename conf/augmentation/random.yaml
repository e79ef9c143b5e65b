# GG-CNN-style continuous sampling: angle ~ U[0, 360), zoom ~ U[zoom_range]
_target_: src.data.transforms.make_augmentation
name: random
zoom_range: [0.5, 1.0]
