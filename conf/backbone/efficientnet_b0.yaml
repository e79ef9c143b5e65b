# torchvision efficientnet_b0; pretrained=true loads ImageNet weights through torchvision's cache
defaults: [_base, _self_]
name: efficientnet_b0
