# @package _global_
# The README's first command: a label-free grasp detector trained on the embedded default (the synthetic
# set in Cornell's format, generated on first use), in about 10 minutes on a laptop CPU, generation
# included. The dense family (detector=unet: a small U-Net predicting grasp quality, angle and width
# maps, trained from scratch on RGB-D) with the crop placed by no label (the image centre); the README's
# "The dense family" section gives the figures of both families.
defaults:
  - override /data: synthetic
  - override /detector: unet
  - override /scheduler: cosine

experiment_name: quickstart
data:
  crop_center: image
  input_size: 96
trainer:
  max_epochs: 40
