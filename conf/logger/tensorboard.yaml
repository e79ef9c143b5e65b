# TensorBoard events in the run folder: tensorboard --logdir outputs/
tensorboard:
  _target_: lightning.pytorch.loggers.TensorBoardLogger
  save_dir: ${run_dir}
  name: ""
  version: tensorboard
  default_hp_metric: false
