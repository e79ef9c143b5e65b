# Several GPUs, or several nodes, through Lightning's DistributedDataParallel: no code of ours changes.
#   python -m src.train trainer=ddp                                  # every GPU of this machine
#   python -m src.train trainer=ddp trainer.num_nodes=2 hydra/launcher=slurm ...   # nodes (Slurm sets the ranks)
#   python -m src.train trainer=ddp trainer.accelerator=cpu trainer.devices=2 trainer.precision=32-true \
#       trainer.sync_batchnorm=false                                 # CPU processes (tests/integration/test_ddp.py)
# Each process draws its share of the epoch (Lightning wraps the epoch sampler in a distributed one);
# the rectangle metric sums its counts across processes (torchmetrics, dist_reduce_fx="sum"); rank 0
# alone writes the run's record. GPUs, nodes and bf16-mixed are untested (no GPU was lent).
defaults:
  - default
  - _self_
accelerator: gpu
devices: -1              # all visible GPUs
num_nodes: 1
strategy: ddp
precision: bf16-mixed
sync_batchnorm: true     # BatchNorm statistics over the whole batch, not each GPU's share
