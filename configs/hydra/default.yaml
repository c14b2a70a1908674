# Where a run writes: outputs/<task>/<run name>/ (override with hydra.run.dir=...). The run name is the
# launch time, or the SLURM job id / torchrun rendezvous id, so every process of a launch (and a requeued
# SLURM job) names the same dir (cvnets.distributed.run_name).
run:
  dir: ${paths.output_root}/${task_name}/${cvnets.run_name:}
sweep:
  dir: ${paths.output_root}/${task_name}/multirun_${now:%Y-%m-%d}_${now:%H-%M-%S}
  subdir: ${hydra.job.num}
output_subdir: ${cvnets.hydra_subdir:}  # rank 0 alone saves .hydra/
job:
  chdir: false
job_logging:
  formatters:
    simple:
      format: "[%(asctime)s][%(name)s][%(levelname)s] %(message)s"
  handlers:
    file:
      filename: ${hydra.runtime.output_dir}/${hydra.job.name}${cvnets.log_suffix:}.log
callbacks:
  sweep_summary:  # after every multirun (-m): summary.csv/.md/.png in the sweep dir (cvnets.sweep)
    _target_: cvnets.sweep.SweepSummary
