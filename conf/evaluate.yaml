# python -m src.evaluate ckpt=PATH [data=cornell data.root=...] [split=val|test|train|all] [crop_center=gt|image|depth]
#                        [jacquard_output=DIR]
# The model and its preprocessing come from the checkpoint; the images and the split from `data`
# (give the training run's data settings to reproduce its val/acc).
defaults:
  - _self_
  - view: default                # (not used: the view is the checkpoint's; a data set may pick its own, as jacquard does)
  - data: synthetic              # cornell | synthetic (conf/data/)
  - override hydra/job_logging: stdout

ckpt: ???                        # a rectgrasp checkpoint, e.g. <run>/checkpoints/best.ckpt
split: val                       # val | test | train | all
crop_center: null                # null: the checkpoint's | gt (uses labels: optimistic) | image | depth
out: null                        # null: <run>/eval/<ckpt name>-<split>-<crop centre>/
seed: 0                          # the training seed (a random split depends on it where data.split_seed is null)
batch_size: null                 # null: data.val_batch_size, as in training's validation
threads: null                    # torch threads; null: torch's default
jacquard_output: null            # a folder: one <view>_<hash>_grasps.txt per image, Jacquard's x;y;theta;w;h
jacquard_grasps: 1               # rectangles per file, most confident first (GR-ConvNet writes the top one)
ensemble: []                     # more checkpoints of ckpt's dense recipe (the same view): their raw maps averaged with ckpt's, decoded as ckpt decodes
member: null                     # k: only the k-th network (0-based) of a checkpoint trained with model.net.members > 1, decoded alone
decode:                          # a dense model's decoding, changed for this evaluation (null: the checkpoint's)
  sigma: null
  min_distance: null
  threshold: null
  jaw_rule: null                 # data | ratio | fixed
  jaw_value: null
  mask_no_data: null             # true: no grasp quality where the view holds no data (black borders)
  tta: null                      # none | flip (the view and its mirror image) | flip2 (and the up-down mirror) | rot4 | d4
  angle_sigma: null              # > 0: angle and width as quality-weighted means around the peak (px)
  rank: null                     # smoothed | raw: the peaks ordered by the raw quality at the peak pixel
gallery:
  correct: 6                     # tiles of correct predictions (left)
  failures: 6                    # tiles of failures, lowest IoU first (right)
  columns: 3
  tile: 200                      # pixels per tile

# no run folder, .hydra/ or log file: the outputs are only those in `out`
hydra:
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false
