"""Segmentation benchmarks, each measured in this one run (compare ratios; shared machines vary).

    .venv/bin/python -m benchmarks.segmentation      # needs the bench extra; ~25 minutes on 2 CPU cores

1. The default `python train.py task=segmentation`: wall time, test mIoU, val mIoU over time.
2. Peer: segmentation_models_pytorch's Unet (resnet18 encoder, no pretrained weights) trained by the same
   command, data, budget and loop (`model=smp_unet`): mIoU at equal wall time and throughput, side by side.
3. Training throughput of the framework against a plain PyTorch loop, same model, data and batch.
4. ONNX Runtime against PyTorch eager latency at batch 1 and 8 (128x128), and generator throughput.
"""

import tempfile
import time
from pathlib import Path

import torch
import torch.nn.functional as F

from benchmarks.common import (
    framework_throughput,
    latency,
    machine,
    plain_throughput,
    table,
    timed_run,
    write_section,
)
from cvnets.data.segmentation import IGNORE_INDEX, ShapeScenesDataset
from cvnets.data.synthetic.scenes import scene_sample
from cvnets.tasks.segmentation import SegmentationTask

STEPS = 40
PEER = ("hydra.searchpath=[file://benchmarks/configs]", "model=smp_unet", "export=false")


def miou_at(curve: list[dict], seconds: float) -> float:
    """Best val mIoU among validations finished within `seconds` of training."""
    seen = [v["val/miou"] for v in curve if v["seconds"] <= seconds]
    return max(seen) if seen else float("nan")


def loss_fn(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    return F.cross_entropy(logits, target, ignore_index=IGNORE_INDEX)


def main() -> None:
    tmp = Path(tempfile.mkdtemp(prefix="cvnets-bench-seg-"))
    ours = timed_run("task=segmentation", "unet", tmp)
    peer = timed_run("task=segmentation", "smp_unet", tmp, *PEER)
    equal = min(ours["curve"][-1]["seconds"], peer["curve"][-1]["seconds"])

    task = SegmentationTask.from_checkpoint(ours["dir"] / "checkpoints" / "best.ckpt")
    peer_task = SegmentationTask.from_checkpoint(peer["dir"] / "checkpoints" / "best.ckpt")
    data = ShapeScenesDataset(4000, "train")
    batch = 16
    fw = framework_throughput(task, data, batch, STEPS, 0, tmp)
    plain = plain_throughput(task, data, batch, STEPS, 0, loss_fn)
    peer_plain = plain_throughput(peer_task, data, batch, STEPS, 0, loss_fn)
    t = time.perf_counter()
    for i in range(200):
        scene_sample(0, "train", i)
    gen = 200 / (time.perf_counter() - t)
    lat = latency(task, ours["dir"] / "model.onnx", (3, 128, 128), {1: 50, 8: 10})

    rows = [
        (
            "default `train.py task=segmentation`: wall time (train, test, export)",
            f"{ours['wall']:.0f} s",
            "<= 600 s",
        ),
        ("test mIoU (synthetic test split, pooled)", f"{ours['test']['miou']:.4f}", ">= 0.90"),
        ("test pixel accuracy", f"{ours['test']['pixel_accuracy']:.4f}", ""),
        (
            "test IoU per class",
            ", ".join(f"{k[4:]} {v:.3f}" for k, v in ours["test"].items() if k.startswith("iou_")),
            "",
        ),
        (
            "val mIoU over time (s: mIoU)",
            ", ".join(f"{v['seconds']:.0f}: {v['val/miou']:.3f}" for v in ours["curve"]),
            "",
        ),
        (
            "peer smp Unet(resnet18): wall time / test mIoU",
            f"{peer['wall']:.0f} s / {peer['test']['miou']:.4f}",
            "",
        ),
        (
            f"val mIoU at equal training time ({equal:.0f} s): cvnets U-Net / smp Unet",
            f"{miou_at(ours['curve'], equal):.4f} / {miou_at(peer['curve'], equal):.4f}",
            "",
        ),
        (
            "training throughput, plain loop: cvnets U-Net / smp Unet",
            f"{plain:.1f} / {peer_plain:.1f} img/s",
            "",
        ),
        ("framework training throughput (cvnets U-Net)", f"{fw:.1f} img/s", ""),
        ("framework / plain loop, same model/data/batch", f"{fw / plain:.2f}", ">= 0.90"),
        (
            "scene generator alone, one core",
            f"{gen:.0f} img/s ({gen / plain:.0f}x what training consumes)",
            "> 1",
        ),
    ]
    for b in (1, 8):
        t, o = lat[f"torch_b{b}_ms"], lat[f"ort_b{b}_ms"]
        rows.append(
            (
                f"latency batch {b} (128x128): PyTorch eager / ONNX Runtime",
                f"{t:.1f} ms / {o:.1f} ms ({t / o:.1f}x)",
                "ORT faster",
            )
        )
    md = f"""## Segmentation (shape scenes, U-Net)

Command: `.venv/bin/python -m benchmarks.segmentation` — {time.strftime("%Y-%m-%d")}, {machine()}.

{table(rows)}
"""
    print(md)
    write_section("segmentation", md)


if __name__ == "__main__":
    main()
