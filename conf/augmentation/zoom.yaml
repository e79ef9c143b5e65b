# the paper's 6 zoom factors: keep 50% .. 100% of the field of view
defaults: [_base, _self_]
name: zoom
angles: [0]
zooms: [0.5, 0.6, 0.7, 0.8, 0.9, 1.0]
