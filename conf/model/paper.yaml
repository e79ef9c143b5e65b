# the paper's head: Linear(F,512)-Tanh-Dropout-Linear(512,512)-Tanh-Dropout-Linear(512,6)-Tanh
head:
  hidden: 512
  dropout: 0.5
  hidden_activation: tanh
  out_activation: tanh   # tanh (paper) | sigmoid | identity
loss: mse                # mse (paper) | smooth_l1
backbone_autocast: auto  # bf16 autocast for the backbone on CPUs with AVX-512 BF16 / AMX: auto | on | off
channels_last: true
