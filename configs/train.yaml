# python train.py [task=classification] [group=option ...] [key=value ...]
defaults:
  - _self_
  - data: digits
  - model: lenet
  - trainer: default
  - callbacks: default
  - logger: csv
  - paths: default
  - hydra: default
  - task: classification
  - experiment: null
  - debug: null

seed: 42
# Resume: a .ckpt path, or "last" for the newest last.ckpt of this task's runs.
ckpt_path: null
test: true
export: true
