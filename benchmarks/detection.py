"""Detection benchmarks, each measured in this one run (compare ratios; shared machines vary).

    .venv/bin/python -m benchmarks.detection      # ~40 minutes on 2 CPU cores (~65 with the peer)

1. The default `python train.py task=detection`: wall time, COCO metrics on the procedural test split,
   val mAP over time; training FLOPs and the share of this machine's matmul peak (at the precision the
   run trains in) they run at.
2. `model=yolov1` trained by the same command and epochs: the course's baseline beside the default.
3. ONNX Runtime (the end-to-end graph, NMS inside) against PyTorch eager + torchvision NMS, batch 1.
4. Real photos (`../shared/data/detection/raccoon`, COCO layout; development data, not the deciding set):
   `train.py task=detection data=coco data.root=...` with the defaults, scored on its val split.
5. Peer: Ultralytics YOLOv8n from scratch (no weights) on the same procedural data in YOLO layout with the
   default run's wall time, and on the raccoon photos at its own defaults with that run's wall time, when
   `ultralytics` is installed (bench extra); said plainly when it is not. A run that fails is a row
   saying why, the other figures are still written.
   `python -m benchmarks.detection peer SECONDS` runs the peer alone;
   `python -m benchmarks.detection peer_photos DIR SECONDS` runs it, at its own defaults, on a COCO folder
   with train/ and val/ (and test/), to set beside `train.py task=detection data=coco data.root=DIR`.
"""

import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from benchmarks.common import (
    REPO,
    ValidationTimer,  # noqa: F401  (named in the overrides below)
    counted_flops,
    cpu_autocast,
    cpu_peaks,
    framework_throughput,
    machine,
    median_time,
    or_failure,
    table,
    timed_run,
    trained_precision,
    write_section,
)
from cvnets.data.detection import ShapeBoxesDataset, collate
from cvnets.data.formats.boxes import read_coco, write_yolo, yolo_labels
from cvnets.tasks.detection import DetectionTask

RACCOON = REPO.parent / "shared" / "data" / "detection" / "raccoon"
STEPS = 30


def coco_row(name: str, m: dict) -> tuple[str, str, str]:
    keys = ("map", "map_50", "map_75", "map_small", "map_medium", "map_large", "mar_100")
    return (f"{name}: " + " / ".join(keys), " / ".join(f"{m[k]:.3f}" for k in keys), "")


def peer_yolov8n(tmp: Path, seconds: float) -> str:
    """Ultralytics YOLOv8n from its yaml (random init) for `seconds` on the same procedural data."""
    names = list(ShapeBoxesDataset(1, "test").class_names)
    for split, n in (("train", 12000), ("val", 200), ("test", 500)):
        ds = ShapeBoxesDataset(n, split, seed=42, image_size=128, scene=_scene())
        write_yolo(tmp / "yolo" / split, [(f"{i:06d}", *ds.sample(i)) for i in range(n)], names)
    # the data's 128 px; batch 32 and no loader processes read more mAP in the same time than its defaults
    # (batch 16, loaders on the other core; docs/BENCHMARKS.md, detection)
    return _train_yolov8n(tmp, names, seconds, imgsz=128, batch=32, workers=0)


def peer_photos(root: Path, seconds: float, tmp: Path) -> str:
    """YOLOv8n with Ultralytics' own defaults (640 px, batch 16, its augmentation) for `seconds` on a COCO
    folder with train/ and val/ (and test/: scored there, else on val/, as `data=coco` does)."""
    names: list[str] = []
    for split in ("train", "val", "test"):
        folder = root / (split if split != "test" or (root / "test").is_dir() else "val")
        records, names = read_coco(folder / "annotations.json")
        out = tmp / "yolo" / split
        (out / "images").mkdir(parents=True), (out / "labels").mkdir()
        for r in records:  # the photos themselves (links), labels as `class cx cy w h`, normalized
            (out / "images" / r.path.name).symlink_to(r.path.resolve())
            keep = ~r.crowd if len(r.crowd) else np.ones(len(r.labels), bool)
            labels = yolo_labels(r.boxes[keep], r.labels[keep], r.height, r.width)
            (out / "labels" / f"{r.path.stem}.txt").write_text(labels)
    return _train_yolov8n(tmp, names, seconds)


def _train_yolov8n(tmp: Path, names: list[str], seconds: float, **options) -> str:
    """Train YOLOv8n from scratch on `tmp/yolo/{train,val,test}` for `seconds`; its test mAP."""
    os.environ.setdefault("YOLO_OFFLINE", "1")  # nothing may download (fonts, weights, telemetry)
    try:
        from ultralytics import YOLO
    except ImportError:
        return "not run: `ultralytics` is not installed (pip install -e .[bench])"
    spec = {"path": str(tmp / "yolo"), "train": "train/images", "val": "val/images", "test": "test/images"}
    (tmp / "yolo.yaml").write_text(json.dumps({**spec, "names": names}))  # JSON is YAML
    model = YOLO("yolov8n.yaml")
    threads = torch.get_num_threads()  # Ultralytics trains on CPU with os.cpu_count() - 1 torch threads
    try:
        model.train(
            data=str(tmp / "yolo.yaml"),
            epochs=100,
            time=seconds / 3600,
            device="cpu",
            plots=False,
            amp=False,
            project=str(tmp),
            name="yolov8n",
            exist_ok=True,
            verbose=False,
            **options,
        )
        size = options.get("imgsz", 640)
        m = model.val(
            data=str(tmp / "yolo.yaml"), split="test", imgsz=size, device="cpu", plots=False, verbose=False
        )
    finally:  # its defaults are its own; this process's thread count is ours (the report names it)
        torch.set_num_threads(threads)
    return f"mAP {m.box.map:.3f} / mAP@0.5 {m.box.map50:.3f} after {seconds:.0f} s"


def _data_config() -> dict:
    """The default run's data config (configs/data/shape_boxes.yaml) as plain data."""
    from omegaconf import OmegaConf

    return OmegaConf.to_container(OmegaConf.load(REPO / "configs/data/shape_boxes.yaml"))


def _scene() -> dict:
    return _data_config()["scene"]


def main() -> None:
    tmp = Path(tempfile.mkdtemp(prefix="cvnets-bench-det-"))
    ours = timed_run("task=detection", "yolo", tmp)  # every other figure needs this one
    v1 = or_failure(lambda: timed_run("task=detection", "yolov1", tmp, "model=yolov1"))
    raccoon = (
        or_failure(lambda: timed_run("task=detection", "raccoon", tmp, "data=coco", f"data.root={RACCOON}"))
        if RACCOON.is_dir()
        else None
    )

    task = DetectionTask.from_checkpoint(ours["dir"] / "checkpoints" / "best.ckpt")
    train = ShapeBoxesDataset(4000, "train", image_size=128, scene=_scene())
    batch = _data_config()["batch_size"]  # the default run's
    x, targets = collate([train[i] for i in range(batch)])
    net = task.net.train().to(memory_format=torch.channels_last)

    def step() -> None:
        with cpu_autocast(trained_precision()):
            out = net(x.contiguous(memory_format=torch.channels_last))
        task.net[1].loss([o.float() for o in out], targets)[0].backward()

    flops_per_image = counted_flops(step, task) / batch
    fw = framework_throughput(task, train, batch, STEPS, 0, tmp)
    peak32, peak16, precision, peak = cpu_peaks()

    import onnxruntime as ort

    task = task.eval().to(memory_format=torch.contiguous_format)
    one = x[:1]
    with torch.inference_mode():
        eager = 1e3 * median_time(lambda: task.detect(one, task.nms), 30)
    session = ort.InferenceSession(str(ours["dir"] / "model.onnx"), providers=["CPUExecutionProvider"])
    onnx = 1e3 * median_time(lambda: session.run(None, {"image": one.numpy()}), 30)
    peer = or_failure(lambda: peer_yolov8n(tmp / "peer", ours["curve"][-1]["seconds"]))
    raccoon_peer = (
        or_failure(lambda: peer_photos(RACCOON, raccoon["wall"], tmp / "raccoon_peer"))
        if isinstance(raccoon, dict)
        else None
    )

    m = ours["test"]
    rows = [
        (
            "default `train.py task=detection`: wall time (train, test, export)",
            f"{ours['wall']:.0f} s",
            "<= 900 s",
        ),
        ("test mAP@0.5 (procedural test split, 500 images)", f"{m['map_50']:.4f}", ">= 0.95"),
        ("test mAP@[.5:.95]", f"{m['map']:.4f}", ">= 0.75"),
        coco_row("default (YOLO n)", m),
        ("test AP per class", ", ".join(f"{k[3:]} {v:.3f}" for k, v in m.items() if k.startswith("ap_")), ""),
        (
            "val mAP over time (s: mAP)",
            ", ".join(f"{v['seconds']:.0f}: {v['val/map']:.3f}" for v in ours["curve"]),
            "",
        ),
        (
            "`model=yolov1`, same command: wall time / test mAP@0.5 / mAP",
            v1
            if isinstance(v1, str)
            else f"{v1['wall']:.0f} s / {v1['test']['map_50']:.4f} / {v1['test']['map']:.4f}",
            "below the default",
        ),
        ("peer Ultralytics YOLOv8n from scratch, same data and wall time", peer, ""),
        (
            "training: FLOPs per image (fwd + bwd) / framework throughput",
            f"{flops_per_image / 1e9:.2f} GFLOP / {fw:.0f} img/s",
            "",
        ),
        (
            "achieved FLOP/s / measured matmul peak bf16 (fp32)",
            f"{flops_per_image * fw / 1e9:.0f} GFLOP/s / {peak16 / 1e9:.0f} ({peak32 / 1e9:.0f}) GFLOP/s = "
            f"{flops_per_image * fw / peak:.1%} of the peak at {precision}",
            "",
        ),
        (
            "latency batch 1 (128x128): PyTorch eager + NMS / ONNX Runtime end to end",
            f"{eager:.1f} ms / {onnx:.1f} ms ({eager / onnx:.1f}x)",
            "ORT faster",
        ),
    ]
    if raccoon is not None:
        rows.append(
            (
                "raccoon photos (160 train / 40 val, real, 256 px), defaults: wall / val mAP@0.5 / mAP",
                raccoon
                if isinstance(raccoon, str)
                else "{wall:.0f} s / {test[map_50]:.3f} / {test[map]:.3f}".format(**raccoon),
                "development set only",
            )
        )
    if raccoon_peer is not None:
        rows.append(
            ("raccoon photos, peer YOLOv8n from scratch at its defaults, same wall time", raccoon_peer, "")
        )
    md = f"""## Detection (shape scenes with boxes, YOLO-style detector)

Command: `.venv/bin/python -m benchmarks.detection` — {time.strftime("%Y-%m-%d")}, {machine()}.

{table(rows)}
"""
    print(md)
    write_section("detection", md)


if __name__ == "__main__":
    if sys.argv[1:2] == ["peer"]:  # the peer alone, e.g. from an environment that has ultralytics
        print(peer_yolov8n(Path(tempfile.mkdtemp(prefix="cvnets-bench-peer-")), float(sys.argv[2])))
    elif sys.argv[1:2] == ["peer_photos"]:  # the peer on your photos: peer_photos DIR SECONDS
        tmp = Path(tempfile.mkdtemp(prefix="cvnets-bench-peer-"))
        print(peer_photos(Path(sys.argv[2]), float(sys.argv[3]), tmp))
    else:
        sys.exit(main())
