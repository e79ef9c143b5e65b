# What every model family has; conf/model/<family>.yaml extends it (defaults: [_base, _self_]) with its
# own keys and its _target_ (the family's class, built by src.train from this node).
family: ???
backbone: ${backbone.name}         # the image backbone (conf/backbone/), or none
pretrained: ${backbone.pretrained}
freeze: ${backbone.freeze}
backbone_lr_mult: ${oc.select:backbone.lr_mult,0.1}   # the encoder's learning rate over the rest's, when backbone.freeze=false
topk: [5]                # also log val/acc_top{k} for these k (when the model gives k rectangles)
iou_threshold: 0.25
angle_threshold: 30.0
backbone_autocast: auto  # bf16 autocast on CPUs with AVX-512 BF16 / AMX: auto | on | off
channels_last: true
optimizer: ${optimizer}
scheduler: ${oc.select:scheduler,null}   # conf/scheduler/, stepped once per epoch
# the view (the `view` node, the one the data module gets): saved in the checkpoint, read back by every tool
preprocessing: ${view}
