# The regressor family (the paper's model): a frozen ImageNet backbone (conf/backbone/) feeds
# Linear(F,512)-Tanh-Dropout-Linear(512,512)-Tanh-Dropout-Linear(512,6)-Tanh, one rectangle per image.
# src.train builds it from this node (_target_); the backbone, the target encoding, the optimizer and
# the view come from their own groups and keys.
_target_: src.models.module.GraspModule
family: regressor
backbone: ${backbone.name}
pretrained: ${backbone.pretrained}
freeze: ${backbone.freeze}
bn: ${backbone.bn}
pool: ${backbone.pool}
pool_size: ${backbone.pool_size}
backbone_lr_mult: ${backbone.lr_mult}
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
topk: [5]                # also log val/acc_top{k} for these k (when K >= k)
loss: mse                # mse (paper) | smooth_l1
output_norm: ${output_norm}
angle: ${angle}
iou_threshold: 0.25
angle_threshold: 30.0
backbone_autocast: auto  # bf16 autocast for the backbone on CPUs with AVX-512 BF16 / AMX: auto | on | off
channels_last: true
optimizer: ${optimizer}
scheduler: ${oc.select:scheduler,null}   # conf/scheduler/, stepped once per epoch
# the view: how inputs are made; saved in the checkpoint, read back by every tool
preprocessing:
  input_size: ${data.input_size}
  crop_size: ${data.crop_size}
  crop_center: ${data.crop_center}
  border: ${oc.select:data.border,replicate}
  depth: ${depth.placement}
