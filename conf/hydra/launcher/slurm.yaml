# Slurm through submitit (pip install -e ".[slurm]"): every job of a sweep becomes one Slurm job
# of a job array; the sweep waits for them and then writes the report.
#   python -m src.train -m experiment=paper_backbones data=cornell trainer=gpu \
#       hydra/launcher=slurm hydra.launcher.partition=gpu hydra.launcher.timeout_min=120
# The values below are placeholders to adapt to the cluster (hydra.launcher.<key>=... on the
# command line, or a copy of this file). Jobs log to <sweep dir>/.submitit/<job id>/.
defaults:
  - submitit_slurm
  - _self_

partition: null          # the cluster's partition, e.g. gpu
account: null            # the account to charge, where the cluster needs one
qos: null
constraint: null         # node features, e.g. a100
timeout_min: 120         # per job: 25 epochs of a frozen backbone take minutes on a GPU
nodes: 1
tasks_per_node: 1
cpus_per_task: 8         # data decoding and the augmentation pipeline
gpus_per_node: 1         # 0 for CPU-only jobs (then leave trainer=default)
mem_gb: 32
array_parallelism: 16    # jobs of the array running at once
max_num_timeout: 0       # requeues after a time-out (a requeued job starts again from scratch)
setup: null              # shell lines run before each job, e.g. ["source ~/venvs/rectgrasp/bin/activate"]
additional_parameters: {}  # other sbatch options, e.g. {mail-type: END}
