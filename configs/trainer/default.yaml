_target_: lightning.pytorch.Trainer
default_root_dir: ${paths.output_dir}
max_epochs: 3
accelerator: auto
devices: 1
num_nodes: 1
strategy: auto
precision: 32-true
deterministic: true
num_sanity_val_steps: 0
log_every_n_steps: 20
check_val_every_n_epoch: 1
gradient_clip_val: null
# The DataModule splits data by rank itself (cvnets.distributed): training shards with equal counts,
# evaluation shards without the padding duplicates Lightning's DistributedSampler adds, so DDP metrics
# equal single-process ones.
use_distributed_sampler: false
