# Cosine annealing stepped after every optimizer step, from the optimizer's lr to eta_min at the run's last step
# (T_max null: the run's optimizer steps, Lightning's trainer.estimated_stepping_batches: trainer.max_epochs x
# data.batches_per_epoch unless trainer.max_steps, accumulate_grad_batches or limit_train_batches change them).
# conf/scheduler/cosine.yaml steps once per epoch instead, so its last epoch runs at lr (1 + cos(pi (E - 1) / E)) / 2
# (half the lr over 2 epochs, 0.03 of it over 9).
_target_: torch.optim.lr_scheduler.CosineAnnealingLR
_partial_: true
T_max: null
eta_min: 0.0
interval: step
