# @package _global_
# python train.py debug=smoke: seconds, every stage of the pipeline exercised, on whatever trainer was
# chosen (trainer=ddp debug=smoke: a few batches per rank). It sets the limits itself rather than choosing
# a trainer config, since a trainer=... on the command line would win over that choice.
trainer:
  max_epochs: 1  # also over what a task config sets
  val_check_interval: 1.0  # once, at the end of the few batches
  limit_train_batches: 4
  limit_val_batches: 2
  limit_test_batches: 2
  log_every_n_steps: 1
  enable_model_summary: false

data:
  num_workers: 0
  batch_size: 16
