# the paper's 8 rotations, k * 45 degrees
defaults: [_base, _self_]
name: rotate
angles: [0, 45, 90, 135, 180, 225, 270, 315]
zooms: [1.0]
