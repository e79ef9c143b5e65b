# one folder per job; no chdir (the run folder is read from HydraConfig)
run:
  dir: outputs/runs/${now:%Y-%m-%d}/${now:%H-%M-%S}
sweep:
  dir: outputs/multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
  subdir: ${hydra.job.num}_${hydra.job.override_dirname}
job:
  chdir: false
  config:
    override_dirname:
      kv_sep: "="
      item_sep: ","
      exclude_keys: [experiment, data.root, ckpt_path, resume, trainer.enable_progress_bar]
