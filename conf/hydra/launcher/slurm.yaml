# A SLURM preset for hydra-submitit-launcher: `hydra/launcher=slurm hydra.launcher.partition=NAME`.
# Each job gets cpus_per_task cores (fipwc sets its thread counts from it) and gpus_per_node GPUs
# (use train.device=cuda for agent=ddpg_paper). Install with: pip install -e ".[cluster]".
defaults:
  - submitit_slurm

partition: null          # your cluster's partition
timeout_min: 240         # per job
cpus_per_task: 4
gpus_per_node: 0
mem_gb: 16
nodes: 1
tasks_per_node: 1
array_parallelism: 64    # jobs of one sweep running at once
setup: []                # shell lines run before each job, e.g. ["source .venv/bin/activate"]
