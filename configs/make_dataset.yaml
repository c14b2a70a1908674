# python make_dataset.py task=<task> out=DIR [n=100] [split=train]
defaults:
  - _self_
  - data: digits
  - model: lenet  # unused here, but task configs override it
  - paths: default
  - hydra: default
  - task: classification

seed: 42
out: ???
n: 100
split: train
hydra:
  output_subdir: null
  run:
    dir: ${out}
