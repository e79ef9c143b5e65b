# The dense family (GG-CNN, GR-ConvNet): a network predicts grasp quality, cos 2t, sin 2t and opening
# width for every pixel of the view; the rectangles are read out at the quality map's peaks (src/maps.py).
# The network is model/net=: unet (the default), grconvnet or ggcnn, trained from scratch with no image
# backbone, or encoder_unet, a U-Net decoder over backbone=<image backbone>. The shared keys (metric,
# speed, optimizer, the view) are in _base.yaml.
defaults:
  - _base
  - net: unet
  - _self_
_target_: src.models.dense.DenseGraspModule
family: dense
quality_loss: bce        # bce (on the quality logit) | mse | smooth_l1 (on the quality, as GR-ConvNet)
loss: mse                # on cos 2t, sin 2t and width: mse | smooth_l1
masked: true             # angle and width losses on the grasp pixels only (true) or on every pixel
quality_fraction: 0.333333   # the middle part of each rectangle along its opening that is a grasp pixel (GG-CNN: a third)
quality_shape: box       # the quality target: box (1 on the grasp pixels, GG-CNN) | gaussian (a soft peak at each rectangle's centre, the box's edge at one std)
quality_union: 0.0       # 0: the quality is the labels' maximum | p in (0, 1]: each label's value times p, combined as independent chances (1 - prod(1 - p v)): where several labels agree ranks higher
loss_weights:            # each loss times its weight (1 each: the plain sum of GG-CNN and GR-ConvNet)
  quality: 1.0           # the quality map's loss (every pixel)
  angle: 1.0             # cos 2t and sin 2t (on the grasp pixels when masked)
  width: 1.0             # the opening width
  rank: 0.0              # the quality map as one softmax over the view's pixels against the target's distribution (KL; 0: off)
decode:
  peaks: 5               # rectangles per view, most quality first (top-1 and top-k accuracy)
  sigma: 2.0             # Gaussian smoothing of the quality map, pixels
  min_distance: 4        # non-maximum suppression window half-width, pixels
  threshold: 0.1         # peaks below this quality are dropped (the best pixel is always kept)
  jaw_rule: data         # data: h = (the training labels' median h / w) * w | ratio: h = jaw_value * w (GG-CNN: 0.5) | fixed: h = jaw_value px
  jaw_value: 0.5         # for ratio and fixed (and data's value before fitting)
  mask_no_data: false    # true: no grasp quality where the view holds no data (every channel -1: black borders)
  tta: none              # none | flip: average with the mirrored view (quality, angle, width) | flip2: and the up-down mirror | rot4: the 4 quarter turns | rot8: the 8 turns by 45 degrees (resampled) | d4: all 8 symmetries of the square
  angle_sigma: 0.0       # > 0: angle and width read as quality-weighted Gaussian means (px) around the peak, not the one pixel
  rank: smoothed         # the peaks' order: smoothed (the smoothed quality map's value) | raw (the network's quality at the peak pixel)
