# @package _global_
# python train.py debug=overfit: a model that cannot memorize a couple of batches has a bug. On whatever
# trainer is chosen (like debug=smoke, it sets keys rather than choosing a trainer config).
trainer:
  max_epochs: 40
  overfit_batches: 2
  log_every_n_steps: 1
data:
  num_workers: 0
  batch_size: 16
module:
  scheduler: null
