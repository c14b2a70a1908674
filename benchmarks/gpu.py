"""Training throughput of every task's default model on a CUDA GPU, and its share of the GPU's peak.

    .venv/bin/python -m benchmarks.gpu [--steps 60] [--tasks classification,flow]
    .venv/bin/python -m benchmarks.gpu --cpu      # the same measurement on the CPU (checks the script)

Each task trains with `trainer=gpu` (bf16 autocast, or 16-mixed where the GPU has no bf16; channels_last;
pinned memory; loader workers) at its default batch size through the Lightning Trainer, as `train.py`
does; samples/s is timed over the steps after a warm-up. The share of peak is samples/s x training FLOPs
per sample (torch's FLOP counter on a forward, x3 for forward + backward) over the bf16 matmul FLOP/s
measured on the same GPU in the same run. Without a CUDA GPU it says so and measures nothing.
"""

import argparse
import sys
import tempfile
import time

import lightning as L
import torch
from hydra.utils import instantiate

from benchmarks.common import default_task, forward_flops, machine, peak_flops, write_section
from cvnets.pipeline import trainer_precision

TASKS = ("classification", "segmentation", "bgs", "detection", "flow")
WARMUP = 10  # steps before the clock starts: cuDNN autotuning, allocator growth, loader start-up


class StepClock(L.Callback):
    """Seconds between the end of step WARMUP and the end of the last step (CUDA synchronized)."""

    def __init__(self) -> None:
        self.start: float | None = None
        self.seconds = 0.0
        self.steps = 0

    def _sync(self) -> None:
        if torch.cuda.is_available():
            torch.cuda.synchronize()

    def on_train_batch_end(self, trainer: L.Trainer, *args) -> None:
        self._sync()
        if trainer.global_step == WARMUP:
            self.start = time.perf_counter()
        elif self.start is not None:
            self.seconds, self.steps = time.perf_counter() - self.start, trainer.global_step - WARMUP


def throughput(task_name: str, steps: int, on_cpu: bool) -> dict:
    overrides = ["trainer=gpu"] if not on_cpu else ["data.num_workers=0", "trainer.precision=bf16-mixed"]
    cfg, datamodule, task = default_task(task_name, *overrides)
    clock = StepClock()
    accelerator = "cpu" if on_cpu else "gpu"
    trainer = instantiate(
        cfg.trainer,
        default_root_dir=tempfile.mkdtemp(prefix="cvnets-gpu-bench-"),
        accelerator=accelerator,
        precision=trainer_precision(cfg.trainer.precision, accelerator),
        max_epochs=1,
        max_steps=WARMUP + steps,
        limit_val_batches=0,
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        callbacks=[clock],
    )
    trainer.fit(task, datamodule=datamodule)
    batch = int(cfg.data.batch_size)
    flops = 3 * forward_flops(task, datamodule)
    return {
        "task": task_name,
        "model": cfg.model._target_.rsplit(".", 1)[-1],
        "batch": batch,
        "precision": str(trainer.precision),
        "samples_per_s": clock.steps * batch / clock.seconds,
        "train_flops": flops,
    }


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=60)
    parser.add_argument("--tasks", default=",".join(TASKS))
    parser.add_argument("--cpu", action="store_true", help="measure on the CPU (a check of this script)")
    args = parser.parse_args(argv)
    if not args.cpu and not torch.cuda.is_available():
        print("benchmarks.gpu: no CUDA GPU here (torch.cuda.is_available() is False): nothing measured")
        return 0
    device = "cpu" if args.cpu else "cuda"
    name = "this CPU" if args.cpu else torch.cuda.get_device_name()
    peak16 = peak_flops(torch.bfloat16, n=1536 if args.cpu else 8192, device=device)
    peak32 = peak_flops(torch.float32, n=1536 if args.cpu else 8192, device=device)
    rows = [throughput(t, args.steps, args.cpu) for t in args.tasks.split(",")]
    lines = [
        f"Device: {name}; host: {machine()}. Command: `.venv/bin/python -m benchmarks.gpu"
        f"{' --cpu' if args.cpu else ''}` ({args.steps} timed steps after {WARMUP} warm-up steps).",
        "",
        f"Peak measured now: bf16 matmul {peak16 / 1e12:.1f} TFLOP/s, fp32 {peak32 / 1e12:.1f} TFLOP/s.",
        "",
        "| task | model | batch | precision | samples/s | train GFLOP/sample | share of bf16 peak |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        share = r["samples_per_s"] * r["train_flops"] / peak16
        lines.append(
            f"| {r['task']} | {r['model']} | {r['batch']} | {r['precision']} | {r['samples_per_s']:.0f} "
            f"| {r['train_flops'] / 1e9:.3f} | {share:.1%} |"
        )
    text = "\n".join(lines)
    print(text)
    if not args.cpu:
        write_section("gpu", "## Training throughput on a GPU (benchmarks/gpu.py)\n\n" + text)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
