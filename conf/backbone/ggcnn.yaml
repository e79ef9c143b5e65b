# GG-CNN (Morrison et al., RSS 2018) for model=dense: about 62k parameters, trained from scratch; depth alone with depth=only1
defaults: [_base, _self_]
name: ggcnn
pretrained: false
freeze: false
