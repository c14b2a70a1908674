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
  - hparams_search: null  # e.g. hparams_search=classification_optuna, with -m
  - debug: null

seed: 42
# Resume: a .ckpt path, or "last" for the newest last.ckpt of this task's runs.
ckpt_path: null
# Fine-tune: a .ckpt or a run dir whose weights start a new run (fresh optimizer and schedule, own run
# dir); class rows are matched by class name, new classes start fresh (a warning names them).
init_from: null
test: true
export: true
