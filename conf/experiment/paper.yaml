# @package _global_
# The paper's protocol (Hosseini, Masouleh, Kalhor, ICSPIS 2020, Sec. III-IV and Table I), one run:
#   python -m src.train experiment=paper data=cornell
# Every other experiment in this folder starts from it (its defaults list names `paper`) and
# sweeps one question over it; any key can still be overridden on the command line.
defaults:
  - override /backbone: alexnet          # the paper's best backbone (Table II)
  - override /depth: blue                # depth replaces the blue channel (Sec. III-B)
  - override /augmentation: rotate_zoom  # 8 rotations x 6 zooms (Sec. III-C)

experiment_name: paper
output_norm: true      # Eq. 6
angle: sincos          # the paper's (sin t, cos t)
model:
  head:
    out_activation: tanh
trainer:
  max_epochs: 25       # Table I
data:
  batch_size: 128      # Table I
  batches_per_epoch: 100
  split: sequential    # split ratio 0.9, in data set order
  val_fraction: 0.1
  test_fraction: 0.0
  folds: 1
  fold: 0
  crop_center: gt      # the literature's crop around the labels' mean centre (optimistic)
optimizer:
  lr: 5.0e-4           # Adam
