# python train.py -m hydra/launcher=slurm [hparams_search=...] key=a,b ...: one SLURM job per sweep point
# (hydra-submitit-launcher), sized from the trainer config: trainer.num_nodes nodes, one task per device
# (Lightning's SLURM environment then starts DDP from srun's tasks). Edit partition/account for your site.
# Timeouts and preemption: submitit signals the job (USR2) signal_delay_s before the limit and requeues it
# up to max_num_timeout times; the requeued job resumes from the newest checkpoint of its run dir.
defaults:
  - submitit_slurm

timeout_min: 240
nodes: ${trainer.num_nodes}
tasks_per_node: ${trainer.devices}
gpus_per_node: ${cvnets.gpus_per_node:${trainer.accelerator},${trainer.devices}}
cpus_per_task: 8
mem_gb: 64
partition: null  # your site's partition
account: null
signal_delay_s: 120
max_num_timeout: 3
setup: []  # shell lines before srun, e.g. ["source .venv/bin/activate"]
