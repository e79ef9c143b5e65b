# @package _global_
# Hyper-parameter search of the head with Optuna (TPE), maximising the value main() returns
# (val/acc_best of each trial). Needs `pip install -e ".[optuna]"`.
#   python -m src.train -m hparams_search=optuna experiment=paper data=cornell
#   python -m src.train -m hparams_search=optuna hydra.sweeper.n_trials=50 hydra/launcher=joblib
# Use it with a single-configuration experiment (paper, or none): a sweep axis an experiment
# sets in hydra.sweeper.params (e.g. seed: 0,1,2,3,4) would become a searched choice here.
# Each trial is one job folder of the sweep; the report (python -m src.report <sweep dir>) has one
# row per trial and optimization_results.yaml holds the best parameters.
defaults:
  - override /hydra/sweeper: optuna
  - override /hydra/sweeper/sampler: tpe

hydra:
  sweep:
    subdir: ${hydra.job.num}   # trial folders by number: sampled floats make override names too long
  sweeper:
    direction: maximize
    study_name: ${experiment_name}
    storage: null        # e.g. sqlite:///outputs/optuna.db to keep (and resume) the study
    n_trials: 20
    n_jobs: 1            # trials launched per batch: 1 lets TPE learn from every trial; raise it
                         # to the parallel launcher's width (hydra/launcher=joblib n_jobs)
    max_failure_rate: 0.5  # a failed trial (NaN) is recorded as failed; more than this share of a
                           # batch failing stops the search
    sampler:
      seed: 0
    params:
      optimizer.lr: tag(log, interval(1e-5, 1e-2))
      model.head.dropout: interval(0.0, 0.7)
      model.head.hidden: choice(256, 512, 1024)
