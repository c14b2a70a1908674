# A few batches on the CPU: proves the whole pipeline runs, not that the model learns.
defaults:
  - default
accelerator: cpu
devices: 1
max_epochs: 1
limit_train_batches: 4
limit_val_batches: 2
limit_test_batches: 2
log_every_n_steps: 1
enable_model_summary: false
