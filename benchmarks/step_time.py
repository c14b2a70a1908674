"""Seconds per training step of a task's default configuration, on one fixed batch (no data loading, no
Trainer): the figure for comparing two versions of the code on one machine, run one after the other, as
docs/BENCHMARKS.md does for the memory-format changes.

    python -m benchmarks.step_time TASK [STEPS] [key=value ...]

The task's own training_step (loss included) with its optimizer's settings, in the precision the task
trains at on this CPU, after two warm-up steps.
"""

import sys
import time

import torch
from hydra.utils import instantiate

from benchmarks.common import cpu_autocast, default_task, machine, trained_precision


def step_time(task_name: str, steps: int = 10, *overrides: str) -> float:
    cfg, datamodule, task = default_task(task_name, *overrides)
    task.on_fit_start()  # the memory format training uses
    batch = task.transfer_batch_to_device(next(iter(datamodule.train_dataloader())), torch.device("cpu"), 0)
    task.log = task.log_dict = lambda *args, **kwargs: None  # nothing to log to without a Trainer
    opt = instantiate(dict(task.hparams.optimizer, _partial_=True))(task.parameters())  # as configured
    precision = trained_precision(str(cfg.trainer.precision))
    task.train()

    def step() -> None:
        with cpu_autocast(precision):
            loss = task.training_step(batch, 0)
        opt.zero_grad()
        loss.backward()
        opt.step()

    for _ in range(2):
        step()
    t = time.perf_counter()
    for _ in range(steps):
        step()
    return (time.perf_counter() - t) / steps


def main() -> None:
    if len(sys.argv) < 2:
        raise SystemExit(__doc__)
    name, rest = sys.argv[1], sys.argv[2:]
    steps = int(rest.pop(0)) if rest and rest[0].isdigit() else 10
    seconds = step_time(name, steps, *rest)
    print(f"{name}: {seconds:.3f} s per training step ({steps} steps) on {machine()}")


if __name__ == "__main__":
    main()
