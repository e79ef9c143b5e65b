# torchvision mobilenet_v3_large; pretrained=true loads ImageNet weights through torchvision's cache
defaults: [_base, _self_]
name: mobilenet_v3_large
