# torchvision convnext_tiny; pretrained=true loads ImageNet weights through torchvision's cache
defaults: [_base, _self_]
name: convnext_tiny
