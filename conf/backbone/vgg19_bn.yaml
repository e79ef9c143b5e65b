# torchvision vgg19_bn; pretrained=true loads ImageNet weights through torchvision's cache
defaults: [_base, _self_]
name: vgg19_bn
