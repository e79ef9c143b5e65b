# No image backbone: the dense family's networks trained from scratch (model/net=unet | grconvnet | ggcnn)
# take the view themselves, so none of an image backbone's settings (bn, pool, lr_mult) apply. The
# regressor needs an image backbone.
name: none
pretrained: false
freeze: false
