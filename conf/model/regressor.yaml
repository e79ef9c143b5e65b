# The regressor family (the paper's model): a frozen ImageNet backbone (conf/backbone/) feeds
# Linear(F,512)-Tanh-Dropout-Linear(512,512)-Tanh-Dropout-Linear(512,6)-Tanh, one rectangle per image.
# The shared keys (metric, speed, optimizer, the view) are in _base.yaml.
defaults: [_base, _self_]
_target_: src.models.module.GraspModule
family: regressor
# an image backbone's settings (conf/backbone/_base.yaml); backbone=none has none, and is refused by the model
bn: ${oc.select:backbone.bn,eval}
pool: ${oc.select:backbone.pool,native}
pool_size: ${oc.select:backbone.pool_size,4}
head:
  hidden: 512
  dropout: 0.5
  hidden_activation: tanh
  out_activation: tanh   # tanh (paper) | sigmoid | identity
  hypotheses: 1          # K > 1: K rectangles + K confidences, trained winner-takes-all
  confidence: shared     # K > 1: logits from the head's last hidden layer (shared) or a scoring MLP (separate)
assign: random           # random (paper): a random positive per step | nearest: the positive nearest the prediction
others_weight: 0.05      # K > 1: weight of the regression loss of the hypotheses that did not win
confidence_weight: 1.0   # K > 1: weight of the cross-entropy that trains the confidences
loss: mse                # mse (paper) | smooth_l1
# Eq. 6: x, y, w, h divided by the input size and sin/cos mapped to (v + 1) / 2
output_norm: true
# sincos: the paper's (sin t, cos t); sincos2: (sin 2t, cos 2t), continuous over the half turn
angle: sincos
