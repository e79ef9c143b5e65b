# torchvision resnet50; pretrained=true loads ImageNet weights through torchvision's cache
defaults: [_base, _self_]
name: resnet50
