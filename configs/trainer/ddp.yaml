# Data parallel over processes: trainer.devices=N per node, trainer.num_nodes=M nodes (README: Lightning's
# launcher, torchrun, SLURM). All ranks of a launch write into one run dir; rank 0 alone writes files.
defaults:
  - default
accelerator: auto
devices: 2
strategy:
  _target_: cvnets.distributed.ddp
  timeout_min: 10  # a collective that a peer never joins fails after this, instead of hanging
sync_batchnorm: false  # true on GPUs for small per-device batches (not supported on CPU)
