# @package _global_
# python train.py -m hparams_search=bgs_optuna [hydra.sweeper.n_trials=N] [key=value ...]
# Optuna's TPE over the space below, maximize val/f_measure (train.py returns the best validation
# score, never a test one). Each trial is one run dir under the sweep dir; the sweep dir also gets
# optimization_results.yaml (best parameters and value) and summary.csv/.md/.png.
# Cost: the default run's time per trial.
defaults:
  - override /task: bgs
  - override /hydra/sweeper: optuna
  - override /hydra/sweeper/sampler: tpe

hydra:
  sweeper:
    direction: maximize
    study_name: bgs
    storage: null  # in memory; an sqlite:///file.db URL keeps the study across sweeps
    n_trials: 12
    n_jobs: 1      # trials at once; with hydra/launcher=local_parallel or slurm they run in parallel
    sampler:
      seed: ${seed}
      n_startup_trials: 4  # random trials before TPE models the space
    params:
      module.optimizer.lr: tag(log, interval(0.001, 0.02))
      module.optimizer.weight_decay: tag(log, interval(0.00001, 0.01))
      model.base_width: choice(8, 16, 24)
