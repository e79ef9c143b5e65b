# A U-Net decoder over an image backbone's multi-scale features (strides 2..16): the backbone group picks
# the encoder (pretrained, frozen with backbone.freeze=true or fine-tuned).
#   python -m src.train model=dense model/net=encoder_unet backbone=efficientnet_lite0
name: encoder_unet
channels: 32       # the decoder's width
