# the paper's set: 8 rotations x 6 zooms = 48 variants
defaults: [_base, _self_]
name: rotate_zoom
angles: [0, 45, 90, 135, 180, 225, 270, 315]
zooms: [0.5, 0.6, 0.7, 0.8, 0.9, 1.0]
