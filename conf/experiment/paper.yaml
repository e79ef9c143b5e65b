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
model:
  output_norm: true    # Eq. 6
  angle: sincos        # the paper's (sin t, cos t)
  head:
    out_activation: tanh
# Table I and the split live once, in src/paper.py (PROTOCOL), read through the ${paper:KEY} resolver
trainer:
  max_epochs: ${paper:max_epochs}
data:
  batch_size: ${paper:batch_size}
  batches_per_epoch: ${paper:batches_per_epoch}
  split: ${paper:split}                 # the first images train, the last validate, in data set order
  val_fraction: ${paper:val_fraction}
  test_fraction: ${paper:test_fraction}
  folds: 1
  fold: 0
view:
  crop_center: gt      # the literature's crop around the labels' mean centre (optimistic)
optimizer:
  lr: ${paper:lr}      # Adam
