# What every augmentation set has; conf/augmentation/<name>.yaml extends it (defaults: [_base, _self_]).
_target_: src.data.transforms.make_augmentation
name: ???
flip: false        # true: mirror half the training views left-right (before rotating them)
shift: 0.0         # move each training crop's centre by up to this fraction of the crop size, per axis
