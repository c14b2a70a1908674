"""Helpers shared by the benchmark scripts: machine description, timing, and writing the results doc."""

import functools
import json
import os
import platform
import re
import statistics
import subprocess
import sys
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import lightning as L
import onnxruntime as ort
import torch
from lightning.pytorch.loggers import CSVLogger
from torch.utils.data import DataLoader

from cvnets.callbacks import ResumeDataPosition, SeedEveryStep
from cvnets.data.sampler import EpochShuffleSampler

T = TypeVar("T")

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / "docs" / "BENCHMARKS.md"


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (
        f"{cpu}, {os.cpu_count()} cores, torch {torch.__version__} ({torch.get_num_threads()} threads), "
        f"Python {platform.python_version()}"
    )


def median_time(fn: Callable[[], object], repeats: int, warmup: int = 3) -> float:
    """Median seconds of `fn()` over `repeats` calls after `warmup` calls."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def or_failure(measure: Callable[[], T]) -> T | str:
    """`measure()`, or, when it fails, the reason as a row's text: one failed run of a long benchmark
    must not lose the figures the others measured (its traceback is printed above the table)."""
    try:
        return measure()
    except Exception as e:  # any failure of one measurement is reported, not raised
        traceback.print_exc()
        return f"failed: {type(e).__name__}: {e}"


def run_train(*overrides: str, run_dir: Path) -> float:
    """Run `python train.py overrides` as a user would; returns its wall time in seconds."""
    t = time.perf_counter()
    subprocess.run(
        [sys.executable, str(REPO / "train.py"), *overrides, f"hydra.run.dir={run_dir}"], check=True, cwd=REPO
    )
    return time.perf_counter() - t


def timed_run(task: str, name: str, tmp: Path, *overrides: str) -> dict:
    """`train.py task overrides` into `tmp/name`, timing every validation: wall time, test metrics, the
    val curve (ValidationTimer rows) and the run dir."""
    timer = (
        "+callbacks.val_timer._target_=benchmarks.common.ValidationTimer",
        f"+callbacks.val_timer.path={tmp}/{name}.jsonl",
    )
    run_dir = tmp / name
    wall = run_train(task, *overrides, *timer, run_dir=run_dir)
    curve = [json.loads(line) for line in (tmp / f"{name}.jsonl").read_text().splitlines()]
    return {
        "wall": wall,
        "test": json.loads((run_dir / "metrics.json").read_text()),
        "curve": curve,
        "dir": run_dir,
    }


def write_section(name: str, markdown: str) -> None:
    """Replace the section between this benchmark's markers in docs/BENCHMARKS.md (or append it)."""
    start, end = f"<!-- {name}:start -->", f"<!-- {name}:end -->"
    text = DOC.read_text() if DOC.exists() else "# Benchmarks\n"
    block = f"{start}\n{markdown.strip()}\n{end}"
    pattern = re.compile(re.escape(start) + ".*?" + re.escape(end), re.S)
    text = (
        pattern.sub(lambda _: block, text) if pattern.search(text) else text.rstrip() + "\n\n" + block + "\n"
    )
    DOC.parent.mkdir(exist_ok=True)
    DOC.write_text(text)


class ValidationTimer(L.Callback):
    """Appends (seconds since fit start, step, metrics) after each validation to `path` as JSON lines."""

    def __init__(self, path: str) -> None:
        self.path = Path(path)
        self.start = 0.0

    def on_fit_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self.start = time.perf_counter()
        if trainer.is_global_zero:
            self.path.write_text("")

    def on_validation_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if not trainer.is_global_zero:  # one row per validation, whatever the number of ranks
            return
        row = {k: float(v) for k, v in trainer.callback_metrics.items() if k.startswith("val/")}
        row.update(seconds=time.perf_counter() - self.start, step=trainer.global_step)
        with self.path.open("a") as f:
            f.write(json.dumps(row) + "\n")


def loader(dataset, batch: int, workers: int) -> DataLoader:
    return DataLoader(
        dataset,
        batch_size=batch,
        sampler=EpochShuffleSampler(len(dataset)),
        num_workers=workers,
        persistent_workers=workers > 0,
        collate_fn=getattr(dataset, "collate_fn", None),
    )


def framework_throughput(
    task: L.LightningModule,
    dataset,
    batch: int,
    steps: int,
    workers: int,
    tmp: Path,
    precision: str = "32-true",
) -> float:
    """Images/s of `steps` training steps through the Trainer with the framework's own callbacks, at
    `precision` (pass the task config's, e.g. bf16-mixed, to time what the default run does)."""
    import torch

    torch.manual_seed(0)
    trainer = L.Trainer(
        accelerator="cpu",
        devices=1,
        max_epochs=1,
        limit_train_batches=steps,
        limit_val_batches=0,
        deterministic=True,
        logger=CSVLogger(tmp),
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        callbacks=[SeedEveryStep(0), ResumeDataPosition()],
        precision=precision,
    )
    t = time.perf_counter()
    trainer.fit(task, train_dataloaders=loader(dataset, batch, workers))
    return steps * batch / (time.perf_counter() - t)


@functools.cache  # decided once per run, so the fallback is logged once
def trained_precision(precision: str = "bf16-mixed") -> str:
    """The precision a run configured with `precision` trains at on this CPU (32-true without bf16)."""
    from cvnets.pipeline import trainer_precision

    return trainer_precision(precision, "cpu")


def cpu_autocast(precision: str):
    """The autocast Lightning's `precision` applies on a CPU (none for 32-true), for hand-written loops."""
    import torch

    return torch.autocast("cpu", dtype=torch.bfloat16, enabled=str(precision).startswith("bf16"))


def plain_throughput(
    task: L.LightningModule, dataset, batch: int, steps: int, workers: int, loss_fn
) -> float:
    """The loop a PyTorch user writes by hand around the task's own network, optimizer and schedule."""
    import torch

    torch.manual_seed(0)
    hp = task.hparams
    fmt = torch.channels_last if hp.get("channels_last") else torch.contiguous_format
    model = task.net.train().to(memory_format=fmt)
    opt_kwargs = {k: v for k, v in hp.optimizer.items() if k != "_target_"}
    opt = torch.optim.AdamW(model.parameters(), **opt_kwargs)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=opt_kwargs["lr"], total_steps=steps)
    t = time.perf_counter()
    for i, (x, y) in enumerate(loader(dataset, batch, workers)):
        if i == steps:
            break
        loss = loss_fn(model(x.contiguous(memory_format=fmt)), y)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
    return steps * batch / (time.perf_counter() - t)


def latency(
    task: L.LightningModule, onnx_path: Path, shape: tuple[int, ...], batches: dict[int, int]
) -> dict:
    """Median ms per call of PyTorch eager and ONNX Runtime, per batch size ({batch: repeats})."""
    import torch

    task = task.eval().to(memory_format=torch.contiguous_format)
    session = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    out = {}
    for b, reps in batches.items():
        x = torch.rand(b, *shape)
        with torch.inference_mode():
            out[f"torch_b{b}_ms"] = 1e3 * median_time(lambda x=x: task(x), reps)
        xn = x.numpy()
        out[f"ort_b{b}_ms"] = 1e3 * median_time(lambda xn=xn: session.run(None, {"image": xn}), reps)
    return out


def table(rows: list[tuple[str, str, str]]) -> str:
    return "| measure | result | target |\n| --- | --- | --- |\n" + "\n".join(
        f"| {a} | {b} | {c} |" for a, b, c in rows
    )


def cpu_peaks() -> tuple[float, float, str, float]:
    """This CPU's fp32 and bf16 matmul peaks, the precision the bf16-mixed defaults train at here, and the
    peak at that precision (what a training run's achieved FLOP/s is a share of)."""
    import torch

    peak32, peak16 = peak_flops(torch.float32), peak_flops(torch.bfloat16)
    precision = trained_precision()
    return peak32, peak16, precision, peak16 if precision.startswith("bf16") else peak32


def peak_flops(dtype, n: int = 1536, reps: int = 10, device: str = "cpu") -> float:
    """This machine's matmul FLOP/s in `dtype` (bf16 runs ~4x fp32 on CPUs with AMX), measured now."""
    import torch

    a, b = torch.randn(n, n, dtype=dtype, device=device), torch.randn(n, n, dtype=dtype, device=device)
    if device == "cpu":
        return 2 * n**3 / median_time(lambda: a @ b, reps)
    k = 10  # several products per timed call, synchronized once, so launch overhead does not count

    def products() -> None:
        for _ in range(k):
            a @ b
        torch.cuda.synchronize()

    return k * 2 * n**3 / median_time(products, reps)


def default_task(task_name: str, *overrides: str):
    """The config, DataModule and task that `python train.py task=<task_name> overrides` would build."""
    from hydra import compose, initialize_config_dir

    from cvnets.cli import set_project_root
    from cvnets.pipeline import build_datamodule, build_task, data_shape

    set_project_root(str(REPO / "train.py"))
    with initialize_config_dir(str(REPO / "configs"), version_base="1.3"):
        cfg = compose("train", overrides=[f"task={task_name}", *overrides])
    datamodule = build_datamodule(cfg)
    return cfg, datamodule, build_task(cfg, **data_shape(datamodule))


def forward_flops(task, datamodule, split: str = "val", count: int = 2) -> float:
    """Forward FLOPs per sample of `task` on `count` samples of a split (torch's FLOP counter)."""
    import torch
    from torch.utils.data import default_collate

    ds = datamodule.dataset(split)
    collate = getattr(ds, "collate_fn", None) or default_collate
    inputs = collate([ds[i] for i in range(count)])[0]
    inputs = tuple(inputs) if isinstance(inputs, list | tuple) else (inputs,)
    device = next(task.parameters()).device
    inputs = tuple(x.to(device) for x in inputs)
    task.eval()
    with torch.no_grad():
        return counted_flops(lambda: task(*inputs), task) / count


def counted_flops(step: Callable[[], object], module) -> float:
    """FLOPs of `step()` (e.g. a forward and backward), counted by torch's FLOP counter; grads cleared."""
    from torch.utils.flop_counter import FlopCounterMode

    with FlopCounterMode(display=False) as counter:
        step()
    module.zero_grad()
    return float(counter.get_total_flops())
