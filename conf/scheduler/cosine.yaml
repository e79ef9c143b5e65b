# Cosine annealing of the learning rate over the run (Loshchilov & Hutter, ICLR 2017), stepped once per epoch
_target_: torch.optim.lr_scheduler.CosineAnnealingLR
_partial_: true
T_max: ${trainer.max_epochs}
eta_min: 0.0
