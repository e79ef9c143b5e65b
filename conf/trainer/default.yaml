# Lightning Trainer arguments
max_epochs: 25
accelerator: auto
devices: 1
precision: 32-true       # bf16-mixed on GPUs
log_every_n_steps: 10
num_sanity_val_steps: 0
enable_progress_bar: auto   # auto: a live bar on a terminal, one line per epoch in a log file | true | false
enable_model_summary: false
deterministic: false
