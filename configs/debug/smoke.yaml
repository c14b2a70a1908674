# @package _global_
# python train.py debug=smoke: seconds on a CPU, every stage of the pipeline exercised.
defaults:
  - override /trainer: smoke

trainer:
  max_epochs: 1  # also over what a task config sets

data:
  num_workers: 0
  batch_size: 16
