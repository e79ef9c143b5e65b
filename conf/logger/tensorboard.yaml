# TensorBoard events in the run folder: tensorboard --logdir outputs/
tensorboard: true
