# rectgrasp training: the paper's protocol (Hosseini et al., ICSPIS 2020) on the default data.
# Every key can be overridden on the command line, e.g. `python -m src.train backbone=vgg19_bn`.
defaults:
  - _self_
  - view: default              # how inputs are made: view.input_size, .crop_size, .crop_center, .border (conf/view/)
  - data: synthetic            # cornell | synthetic
  - backbone: efficientnet_lite0   # alexnet | vgg19_bn | resnet50 | ... | none (conf/backbone/)
  - augmentation: rotate_zoom  # none | rotate | zoom | rotate_zoom (paper) | random
  - depth: blue                # blue (paper) | red | green | none | only | only1 | rgbd4
  - cache: auto                # auto | on | off: the frozen-backbone feature cache (conf/cache/)
  - scheduler: null            # the learning-rate schedule: null (constant, the paper) | cosine | cosine_steps (conf/scheduler/)
  - model: regressor           # regressor (the paper's) | dense (grasp maps; its network: model/net=unet | grconvnet | ggcnn | encoder_unet)
  - trainer: default
  - logger: tensorboard
  - callbacks: default
  - hydra: default
  - detector: null             # a whole detector recipe (conf/detector/): paper_regressor | best_regressor | unet | ...
  - experiment: null
  - hparams_search: null       # optuna: Hydra's Optuna sweeper over lr, dropout, head width

task_name: train
run_dir: null      # the job's folder; src.train sets it (Hydra's run or sweep subdir), callbacks and loggers use it
experiment_name: null   # set by conf/experiment/*; groups jobs in the report
detector_name: null     # set by conf/detector/*: the recipe's name (the record's `detector`; src.data.synthetic.calibrate pairs runs by it)
seed: 0
skip_completed: true  # in a multirun, a job whose folder holds a completed record of the same settings is skipped
threads: null      # torch threads per job; null: all cores, shared out among parallel joblib jobs
ckpt_path: null    # resume from this checkpoint
resume: false      # resume from <run dir>/checkpoints/last.ckpt
test: true         # evaluate best.ckpt on the test split after training, when there is one
score_other_protocol: true  # also score best.ckpt on val with the other crop protocol (GT-centred <-> label-free)
record_latency: true        # time the trained model's batch-1 forward + decode (latency_ms in metrics.json)

eval:
  augment: false   # true: the paper's augmented validation (random variants, batches x batch_size views)
  batches: 100
  batch_size: 10

optimizer:
  _target_: torch.optim.Adam
  _partial_: true
  lr: 5.0e-4
  weight_decay: 0.0
  fused: true     # one fused kernel per step: 3x faster than the default on CPU

