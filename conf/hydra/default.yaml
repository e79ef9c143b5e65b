# one folder per job; no chdir (the run folder is read from HydraConfig)
run:
  dir: outputs/runs/${now:%Y-%m-%d}/${now:%H-%M-%S}
sweep:
  dir: outputs/multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
  # the job number, then its overrides (shortened with a hash past 120 characters: file-name limits)
  subdir: ${hydra.job.num}_${short:${hydra.job.override_dirname}}
job:
  chdir: false
  config:
    override_dirname:
      kv_sep: "="
      item_sep: ","
      exclude_keys: [experiment, hparams_search, data.root, ckpt_path, resume, cache.dir, threads,
                     logger, trainer.enable_progress_bar, data.decode_workers,
                     callbacks.image_grid.every_n_epochs]
# after a multirun, write report.md / report.csv / gains.csv / plots/ into the sweep folder
# (src/report/; a report problem is logged and never fails the sweep). hydra.callbacks.report.enabled=false
# skips it. Then a sweep in which any job failed exits with status 1, its last line "k of n jobs failed;
# sweep folder: ..."; hydra.callbacks.report.exit_nonzero=false exits 0 whatever the jobs did.
callbacks:
  # one owner per run (or sweep) folder: a second run into it is refused, naming the first (src/runlock.py)
  run_lock:
    _target_: src.runlock.RunFolderLock
  report:
    _target_: src.report.ReportCallback
    enabled: true
    out: null      # default: the sweep folder
    plots: true
    exit_nonzero: true
