# Keyed so a single one can be changed or dropped: callbacks.early_stopping=null
model_checkpoint:
  _target_: cvnets.callbacks.RunCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: best
  monitor: val/${headline}
  mode: ${headline_mode}
  save_top_k: 1
  save_last: true
  auto_insert_metric_name: false
  enable_version_counter: false
interrupted_checkpoint:
  _target_: cvnets.callbacks.InterruptedCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: interrupted
signals_between_steps:  # SIGTERM / SLURM requeue handled by all ranks at one step (no DDP deadlock)
  _target_: cvnets.callbacks.SignalsBetweenSteps
resume_data_position:
  _target_: cvnets.callbacks.ResumeDataPosition
seed_every_step:
  _target_: cvnets.callbacks.SeedEveryStep
  seed: ${seed}
lr_monitor:
  _target_: lightning.pytorch.callbacks.LearningRateMonitor
  logging_interval: step
early_stopping: null
