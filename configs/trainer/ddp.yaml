# Multi-device data parallel. On one machine: trainer.devices=N; on a cluster also trainer.num_nodes.
# Lightning launches the extra ranks into this run's own output dir (one dir per run, not per rank).
defaults:
  - default
strategy: ddp
accelerator: auto
devices: 2
sync_batchnorm: false  # true on GPUs for small per-device batches (not supported on CPU)
use_distributed_sampler: true
