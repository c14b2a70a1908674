"""Classification benchmarks, each measured in this one run (timings on shared machines vary: compare ratios).

    .venv/bin/python -m benchmarks.classification          # ~5 minutes on 2 CPU cores

1. The default `python train.py task=classification`: wall time, test accuracy, time to 99% val accuracy.
2. Training throughput of the framework (Lightning task, callbacks, logger) against a plain PyTorch loop
   with the same model, data loader, optimizer and batch size.
3. ONNX Runtime against PyTorch eager latency at batch 1 and 64.
4. Data generation against what training consumes: raw generator rate, and the plain loop fed from memory.
"""

import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch.utils.data import TensorDataset

from benchmarks.common import (
    framework_throughput,
    latency,
    machine,
    plain_throughput,
    run_train,
    table,
    write_section,
)
from cvnets.data.classification import DigitsDataset
from cvnets.data.datamodule import auto_workers
from cvnets.data.synthetic.digits import digit_sample
from cvnets.tasks.classification import ClassificationTask

BATCH, STEPS = 128, 250  # the default config's batch size
WORKERS = auto_workers()  # the default config's loader processes on this machine


def make_task() -> ClassificationTask:
    return ClassificationTask(
        model={"_target_": "cvnets.models.lenet.LeNet"},
        optimizer={"_target_": "torch.optim.AdamW", "lr": 0.004, "weight_decay": 1e-4},
        scheduler={"_target_": "torch.optim.lr_scheduler.OneCycleLR", "max_lr": 0.004, "interval": "step"},
        class_names=[str(i) for i in range(10)],
        in_channels=1,
        image_size=[28, 28],
        mean=[0.1],
        std=[0.25],
    )


def generator_rate(n: int = 3000) -> float:
    t = time.perf_counter()
    for i in range(n):
        digit_sample(0, "train", i)
    return n / (time.perf_counter() - t)


def main() -> None:
    tmp = Path(tempfile.mkdtemp(prefix="cvnets-bench-"))
    run_dir = tmp / "default"
    timer = (
        "+callbacks.val_timer._target_=benchmarks.common.ValidationTimer",
        f"+callbacks.val_timer.path={tmp}/val.jsonl",
    )
    wall = run_train("task=classification", *timer, run_dir=run_dir)
    test_acc = json.loads((run_dir / "metrics.json").read_text())["accuracy"]
    vals = [json.loads(line) for line in (tmp / "val.jsonl").read_text().splitlines()]
    reach = next((v for v in vals if v["val/accuracy"] >= 0.99), None)

    data = DigitsDataset(60000, "train")
    fw = max(framework_throughput(make_task(), data, BATCH, STEPS, WORKERS, tmp) for _ in range(2))
    plain = max(plain_throughput(make_task(), data, BATCH, STEPS, WORKERS, F.cross_entropy) for _ in range(2))
    samples = [digit_sample(0, "train", i) for i in range(STEPS * BATCH)]
    images = torch.from_numpy(np.stack([s[0] for s in samples]))[:, None]
    memory = TensorDataset(images, torch.tensor([s[1] for s in samples]))
    from_memory = plain_throughput(make_task(), memory, BATCH, STEPS, WORKERS, F.cross_entropy)
    two_workers = plain_throughput(make_task(), data, BATCH, STEPS, 2, F.cross_entropy)
    gen = generator_rate()
    best = ClassificationTask.from_checkpoint(run_dir / "checkpoints" / "best.ckpt")
    lat = latency(best, run_dir / "model.onnx", (1, 28, 28), {1: 500, 64: 100})

    rows = [
        (
            "default `train.py task=classification`: wall time (train, test, export)",
            f"{wall:.0f} s",
            "<= 180 s",
        ),
        ("test accuracy (synthetic test split, 10k)", f"{test_acc:.4f}", ">= 0.990"),
        (
            "time to 99% val accuracy (checked each epoch)",
            f"{reach['seconds']:.0f} s (step {reach['step']})" if reach else "not reached",
            "",
        ),
        ("val accuracy per epoch", ", ".join(f"{v['val/accuracy']:.4f}" for v in vals), ""),
        ("framework training throughput", f"{fw:.0f} img/s", ""),
        ("plain PyTorch loop, same model/data/batch", f"{plain:.0f} img/s", ""),
        ("framework / plain", f"{fw / plain:.2f}", ">= 0.90"),
        (f"loader processes (data.num_workers=auto on {os.cpu_count()} cores)", f"{WORKERS}", ""),
        (
            "digit generator alone, one core",
            f"{gen:.0f} img/s ({gen / plain:.1f}x what training consumes)",
            "> 1",
        ),
        ("plain loop fed from memory (no generation at all)", f"{from_memory:.0f} img/s", ""),
        ("plain loop fed by the generator in 2 worker processes", f"{two_workers:.0f} img/s", ""),
    ]
    for b in (1, 64):
        t, o = lat[f"torch_b{b}_ms"], lat[f"ort_b{b}_ms"]
        rows.append(
            (
                f"latency batch {b}: PyTorch eager / ONNX Runtime",
                f"{t:.3f} ms / {o:.3f} ms ({t / o:.1f}x)",
                "ORT faster",
            )
        )
    md = f"""## Classification (digits, LeNet)

Command: `.venv/bin/python -m benchmarks.classification` — {time.strftime("%Y-%m-%d")}, {machine()}.

{table(rows)}
"""
    print(md)
    write_section("classification", md)
    (tmp / "results.json").write_text(json.dumps({"rows": rows, "latency": lat}, indent=2))


if __name__ == "__main__":
    np.set_printoptions(precision=4)
    main()
