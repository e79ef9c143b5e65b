# @package _global_
# What the real-Cornell recipes share (detector=cornell_quick and cornell_lite0 extend it with their network;
# cornell_full extends cornell_quick):
# 112-px views of the image-centred crop, every training image in 8 rotations (45-degree steps) with black
# borders (as the rotated crops themselves have), grasp maps (the middle half of each rectangle's opening
# as grasp pixels), BCE on quality and masked MSE on angle and width; decoding: each view's maps averaged with
# its mirror image's, peaks found on the smoothed quality map and ranked by the raw quality at the peak, angle
# and width by the grasp pixels' vote, jaws h = the labels' median h / w times w; Adam with a cosine schedule
# over 9 epochs of 4,576 views. docs/results.md, "Real Cornell". The quality target here is the box (and its
# decoding sigma 4, no mask on black borders): cornell_lite0's and the quickstart's; cornell_quick (and so
# cornell_full) overrides model.quality_shape (gaussian), model.decode.sigma (1), model.decode.mask_no_data (true)
# and model.decode.tta (rot4).
defaults:
  - override /model: dense
  - override /depth: blue
  - override /augmentation: rotate
  - override /scheduler: cosine
data:
  batch_size: 32
  batches_per_epoch: 143     # 4,576 views: about every training image of a 5-fold split in each rotation
view:
  input_size: 112
  border: constant    # on fold 0 after 3 epochs: 0.734 against 0.570 with replicated borders
model:
  # the grasp pixels: the middle half of each rectangle along its opening (GG-CNN: a third). On image-wise
  # fold 0, label-free last-5 86.7 % against 84.8 % with a third (85.9 % with the whole rectangle), and
  # 85.0 against 83.6 % before the view moved to torch (docs/results.md, "Real Cornell")
  quality_fraction: 0.5
  decode:
    sigma: 4.0          # fold 0, two checkpoints: 0.836 and 0.852 against 0.734 and 0.805 at sigma 2 (evaluate decode.sigma=)
    # jaws h = (the training labels' median h / w) x w: 0.595 on the real crops (3,696 labels); on the last
    # checkpoints of the 5 image-wise / 5 object-wise folds (with flips) h = 0.6 w gave 86.2 / 84.4 % against
    # 85.1 / 83.3 % for GG-CNN's h = w / 2 (evaluate decode.jaw_rule=ratio decode.jaw_value=...)
    jaw_rule: data
    # the view and its mirror image, averaged: on the five image-wise folds' best checkpoints of this recipe
    # (trained without it) 85.3 % against 83.7 % (evaluate decode.tta=flip; flip2: 84.8 %); twice the forward
    tta: flip
    # angle and width as quality-weighted means over 4 px around the peak, not the one pixel: on the last
    # checkpoints of the 10 runs of docs/results.md's table, image-wise 87.3 % against 86.2 %, object-wise
    # 85.4 against 85.1 % (no fold lower image-wise; evaluate decode.angle_sigma=4)
    angle_sigma: 4.0
    # the peaks (found on the smoothed map) ranked by the network's raw quality at the peak pixel, not by the
    # smoothed map, which favours broad weak blobs: on the last checkpoints of the five image-wise runs of
    # this recipe 89.2 % against 87.3 (every fold at least as high), then checked on runs not used to choose
    # it: the five object-wise folds 87.3 against 85.4, cornell_lite0's folds 0 and 1 89.8 / 89.0 against 89.8 / 88.2
    # (top-5 unchanged; evaluate decode.rank=raw; docs/results.md, "Real Cornell")
    rank: raw
trainer:
  max_epochs: 9
optimizer:
  lr: 1.0e-3
