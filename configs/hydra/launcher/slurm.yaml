# SLURM sweeps through hydra-submitit-launcher (pip install -e '.[cluster]'):
#   python scripts/train.py -m hydra/launcher=slurm seed=0,1,2 trainer=gpu
# Each job of the multirun is one SLURM job (and its own wandb run).
defaults:
  - submitit_slurm

timeout_min: 240
cpus_per_task: 8
gpus_per_node: 1
tasks_per_node: 1
mem_gb: 64
nodes: 1
partition: null
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
