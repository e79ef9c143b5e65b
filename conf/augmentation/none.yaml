_target_: src.data.transforms.make_augmentation
name: none
angles: [0]
zooms: [1.0]
