# Lightning callbacks, each built from its _target_ (src.train); ${run_dir} is the job's folder.
checkpoint:              # checkpoints/best.ckpt, by val/acc
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${run_dir}/checkpoints
  filename: best
  monitor: val/acc
  mode: max
  save_on_train_epoch_end: true
  auto_insert_metric_name: false
  enable_version_counter: false
last_checkpoint:         # checkpoints/last.ckpt every epoch (Lightning 2.6 refreshes save_last only with a top-k save)
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${run_dir}/checkpoints
  filename: last
  monitor: null
  save_top_k: 1
  save_on_train_epoch_end: true
  auto_insert_metric_name: false
  enable_version_counter: false
stop_on_non_finite:      # a NaN/inf training loss stops the run at that batch: status diverged, its samples named
  _target_: src.callbacks.StopOnNonFinite
epoch_line:              # one log line per epoch (scalars and wall time): train.log and the console, bar or not
  _target_: src.callbacks.EpochLine
history:                 # every epoch's scalars, for metrics.json and the report's curves
  _target_: src.callbacks.MetricsHistory
image_grid:              # a grid of validation views in TensorBoard: ground truth green, prediction red
  _target_: src.callbacks.GraspImageLogger
  every_n_epochs: 5      # 0 disables it
  n: 8
ema:                     # validation, checkpoints and the final model use a moving average of the weights
  _target_: src.callbacks.weight_ema
  decay: 0.0             # 0: off; 0.995 averages about the last 200 optimizer steps (a plain mean before 200)
