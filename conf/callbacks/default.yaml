checkpoint:
  monitor: val/acc
  mode: max
image_grid:
  every_n_epochs: 5   # 0 disables the validation image grid
  n: 8
