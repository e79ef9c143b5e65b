defaults: [_base, _self_]
name: none
angles: [0]
zooms: [1.0]
