# python train.py -m hydra/launcher=local_parallel key=a,b ...: sweep points as parallel local processes
# (submitit's local executor, the same code path as hydra/launcher=slurm without a cluster). Give each
# job its share of the cores: e.g. 2 jobs on 8 cores -> cpus_per_task=4.
defaults:
  - submitit_local

timeout_min: 120
nodes: 1
tasks_per_node: 1
gpus_per_node: 0
cpus_per_task: 1
