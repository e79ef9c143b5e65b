# torchvision resnet18; pretrained=true loads ImageNet weights through torchvision's cache
defaults: [_base, _self_]
name: resnet18
