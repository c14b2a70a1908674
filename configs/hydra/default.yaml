# Where a run writes: outputs/<task>/<date>_<time>/ (override with hydra.run.dir=...).
run:
  dir: ${paths.output_root}/${task_name}/${now:%Y-%m-%d}_${now:%H-%M-%S}
sweep:
  dir: ${paths.output_root}/${task_name}/multirun_${now:%Y-%m-%d}_${now:%H-%M-%S}
  subdir: ${hydra.job.num}
job:
  chdir: false
job_logging:
  formatters:
    simple:
      format: "[%(asctime)s][%(name)s][%(levelname)s] %(message)s"
