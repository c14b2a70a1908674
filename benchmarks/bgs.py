"""Background subtraction benchmarks, each measured in this one run (compare ratios; shared machines vary).

    .venv/bin/python -m benchmarks.bgs               # ~27 minutes on 2 AMD EPYC cores with bf16

1. The default `python train.py task=bgs`: wall time, test F-measure (overall, per category), val F over time.
2. The classical methods (MOG2, KNN, ViBe, temporal median) scored by `eval.py task=bgs method=...` on the
   same procedural test videos: a table per category for every method, and frames per second; beside them
   the scene-specific patch CNN (`method=patch_cnn`, trained on each test video's first labelled frames,
   so not a competitor of the scene-independent model: it is not in the "best classical" comparison).
3. Real video: the real fixed-camera clips in ../shared/data/bgs scored the same way where they have
   ground truth (Wallflower WavingTrees: one hand-labelled frame), every method side by side.
4. Streaming with the torch-free runtime at 320x240 (real PETS 2001 frames: JPEG decode, background model,
   network, mask), end to end, against OpenCV MOG2 on the same frames.
5. Framework against a plain loop; ONNX Runtime against eager; generator against what training consumes;
   training speed as a share of this machine's measured matmul peak.
"""

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch
from omegaconf import OmegaConf

from benchmarks.common import (
    REPO,
    ValidationTimer,
    counted_flops,
    cpu_autocast,
    cpu_peaks,
    machine,
    median_time,
    run_train,
    table,
    trained_precision,
    write_section,
)
from cvnets.classical.bgs import make_method
from cvnets.data.bgs import ProceduralVideosDataset
from cvnets.data.datamodule import auto_workers, cores, training_threads
from cvnets.data.synthetic.videos import CATEGORIES
from cvnets.runtime import load_model
from cvnets.runtime.video import read_frames
from cvnets.tasks.bgs import BackgroundSubtractionTask

SHARED = REPO.parent / "shared" / "data" / "bgs"
METHODS = ("mog2", "knn", "vibe", "median")
STEPS = 30


def evaluate(tmp: Path, name: str, *overrides: str) -> dict:
    out = tmp / f"eval_{name}.json"
    cmd = [sys.executable, str(REPO / "eval.py"), "task=bgs", f"metrics_file={out}"]
    subprocess.run([*cmd, f"hydra.run.dir={tmp}/e_{name}", *overrides], check=True, cwd=REPO)
    return json.loads(out.read_text())


def training_flops(task: BackgroundSubtractionTask, batch) -> float:
    """FLOPs of one training step (forward + backward) on `batch`, counted by torch's FLOP counter."""
    (f, e, r), y, _ = batch
    return counted_flops(lambda: task.loss(task(f, e, r).float(), y).backward(), task)


def throughput(
    task: BackgroundSubtractionTask, dataset, batch: int, framework: bool, tmp: Path, workers: int
) -> float:
    """Frames/s of STEPS training steps: the Trainer with the framework's callbacks, or a plain loop, both
    with the default's loader workers and the torch threads it leaves them (cvnets.pipeline.share_cores)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(training_threads(workers) or threads)
    try:
        return _throughput(task, dataset, batch, framework, tmp, workers)
    finally:
        torch.set_num_threads(threads)


def _throughput(task, dataset, batch: int, framework: bool, tmp: Path, workers: int) -> float:
    import lightning as L

    from benchmarks.common import loader
    from cvnets.callbacks import ResumeDataPosition, SeedEveryStep

    torch.manual_seed(0)
    frames = STEPS * batch * dataset.samples_per_clip
    if framework:
        trainer = L.Trainer(
            accelerator="cpu",
            max_epochs=1,
            limit_train_batches=STEPS,
            limit_val_batches=0,
            precision=trained_precision(),
            deterministic=True,
            logger=False,
            enable_checkpointing=False,
            enable_progress_bar=False,
            enable_model_summary=False,
            callbacks=[SeedEveryStep(0), ResumeDataPosition()],
        )
        t = time.perf_counter()
        trainer.fit(task, train_dataloaders=loader(dataset, batch, workers))
        return frames / (time.perf_counter() - t)
    net = task.train().to(memory_format=torch.channels_last)
    opt = torch.optim.AdamW(net.parameters(), lr=1e-3)
    t = time.perf_counter()
    for i, ((f, e, r), y, _) in enumerate(loader(dataset, batch, workers)):
        if i == STEPS:
            break
        with cpu_autocast(trained_precision()):
            logits = net(f, e, r)
        loss = net.loss(logits.float(), y)
        opt.zero_grad()
        loss.backward()
        opt.step()
    return frames / (time.perf_counter() - t)


def stream_fps(
    onnx_path: Path, frames_dir: Path, limit: int = 300, rounds: int = 2
) -> tuple[float, float, tuple]:
    """(CNN runtime frames/s, MOG2 frames/s, frame size) over the same frames, decode included.

    The better of `rounds` passes each, in turn (CNN, MOG2, CNN, ...), as the training throughput is
    taken: one pass of this shared machine read 42-62 frames/s for the same graph within minutes.
    """
    model = load_model(onnx_path)
    files = sorted(frames_dir.iterdir())[:limit]
    best = {"cnn": 0.0, "mog2": 0.0}
    sizes = None
    for _ in range(rounds):
        for kind in best:
            sub = model.stream() if kind == "cnn" else make_method("mog2")  # a fresh background per pass
            t = time.perf_counter()
            for n, (_, frame) in enumerate(read_frames(frames_dir)):
                if n == len(files):
                    break
                sizes = frame.shape
                sub.apply(frame)
            best[kind] = max(best[kind], len(files) / (time.perf_counter() - t))
    return best["cnn"], best["mog2"], sizes


# Wallflower's WavingTrees: its script says the man enters at source frame 242 (in000243 here); before that
# every frame is trees and building alone, so every pixel marked after the start-up is a false alarm.
EMPTY_FRAMES = (51, 242)


def empty_frame_alarms(
    method: str | Path, frames_dir: Path, first_last: tuple[int, int] = EMPTY_FRAMES
) -> float:
    """Mean share of pixels a method marks over frames first..last (1-based) of a video with nothing moving
    in them: the false alarms of a dynamic background, over many frames rather than one labelled one."""
    sub = load_model(method).stream() if isinstance(method, Path) else make_method(method)
    first, last = first_last
    marked = []
    for n, (_, frame) in enumerate(read_frames(frames_dir), start=1):
        if n > last:
            break
        out = sub.apply(frame)
        mask = out["mask"] if isinstance(out, dict) else out
        if n >= first:
            marked.append(float((mask > 127).mean()))
    return sum(marked) / len(marked)


def main() -> None:
    tmp = Path(tempfile.mkdtemp(prefix="cvnets-bench-bgs-"))
    timer = (
        f"+callbacks.val_timer._target_={ValidationTimer.__module__}.ValidationTimer",
        f"+callbacks.val_timer.path={tmp}/curve.jsonl",
    )
    run_dir = tmp / "default"
    wall = run_train("task=bgs", *timer, run_dir=run_dir)
    ours = json.loads((run_dir / "metrics.json").read_text())
    curve = [json.loads(line) for line in (tmp / "curve.jsonl").read_text().splitlines()]
    onnx_path = run_dir / "model.onnx"

    # Every method on the same procedural test videos, through the same eval code.
    scores = {"cvnets CNN (ONNX)": evaluate(tmp, "cnn", f"ckpt_path={onnx_path}")}
    for m in METHODS:
        scores[m] = evaluate(tmp, m, f"method={m}")
    best_classical = max(scores[m]["f_measure"] for m in METHODS)
    scores["patch_cnn (scene-specific)"] = evaluate(tmp, "patch_cnn", "method=patch_cnn")

    # Real video with ground truth: the same command on a CDnet-layout folder.
    real = {}
    wallflower = SHARED / "wallflower_wavingtrees"
    if wallflower.is_dir():
        folder = ("data=cdnet", f"data.root={wallflower}")
        real["cvnets CNN (ONNX)"] = evaluate(tmp, "real_cnn", f"ckpt_path={onnx_path}", *folder)
        real["cvnets CNN (ONNX)"]["alarms"] = empty_frame_alarms(onnx_path, wallflower / "input")
        for m in METHODS:
            real[m] = evaluate(tmp, f"real_{m}", f"method={m}", *folder)
            real[m]["alarms"] = empty_frame_alarms(m, wallflower / "input")

    # Streaming at 320x240 on real frames, end to end, beside MOG2.
    pets = SHARED / "pets2001_ds3_cam1" / "input"
    stream = stream_fps(onnx_path, pets) if pets.is_dir() else None

    best = run_dir / "checkpoints" / "best.ckpt"
    task = BackgroundSubtractionTask.from_checkpoint(best)
    data_cfg = OmegaConf.load(REPO / "configs" / "data" / "videos.yaml")
    train = ProceduralVideosDataset(400, "train", 0, 128, samples_per_clip=data_cfg.samples_per_clip)
    batch, workers = 8, auto_workers(data_cfg.min_workers)

    # the better of two runs each, as for classification: one run of 30 steps read 0.88 or 1.02 (12-17)
    def speed(framework: bool) -> float:
        return throughput(
            BackgroundSubtractionTask.from_checkpoint(best), train, batch, framework, tmp, workers
        )

    plain, fw = max(speed(False), speed(False)), max(speed(True), speed(True))
    t = time.perf_counter()
    for i in range(20):
        train[i]
    gen = 20 * train.samples_per_clip / (time.perf_counter() - t)
    from cvnets.data.bgs import collate

    step_flops = training_flops(task.train(), collate([train[i] for i in range(batch)]))
    flops_per_frame = step_flops / (batch * train.samples_per_clip)
    peak32, peak16, precision, peak = cpu_peaks()
    lat = {}
    session_model = load_model(onnx_path)
    eager = task.eval()
    for b in (1, 8):
        x = [torch.rand(b, 3, 128, 128) for _ in range(3)]
        with torch.inference_mode():
            lat[f"torch{b}"] = 1e3 * median_time(lambda x=x: eager(*x), 20)
        feed = dict(zip(session_model.input_names, (t.numpy() for t in x), strict=True))
        lat[f"ort{b}"] = 1e3 * median_time(lambda feed=feed: session_model.run(feed), 20)

    rows = [
        ("default `train.py task=bgs`: wall time (train, test, export)", f"{wall:.0f} s", "<= 900 s"),
        ("test F-measure (procedural test videos, unseen scenes)", f"{ours['f_measure']:.4f}", ">= 0.90"),
        ("best classical method on the same videos (F)", f"{best_classical:.4f}", ""),
        ("CNN minus best classical", f"{ours['f_measure'] - best_classical:+.4f}", ">= +0.15"),
        (
            "val F over time (s: F)",
            ", ".join(f"{v['seconds']:.0f}: {v['val/f_measure']:.3f}" for v in curve),
            "",
        ),
        (
            f"framework training throughput (as the default: {workers} loader workers, torch on "
            f"{training_threads(workers) or torch.get_num_threads()} of {cores()} cores)",
            f"{fw:.0f} frames/s",
            "",
        ),
        ("plain loop, same model/data/batch", f"{plain:.0f} frames/s", ""),
        ("framework / plain", f"{fw / plain:.2f}", ">= 0.90"),
        (
            f"training FLOPs per frame (fwd + bwd) / share of the measured matmul peak at {precision}",
            f"{flops_per_frame / 1e9:.2f} GFLOP / {fw * flops_per_frame / peak:.1%} "
            f"(peak bf16 {peak16 / 1e9:.0f}, fp32 {peak32 / 1e9:.0f} GFLOP/s)",
            "",
        ),
        (
            "clip generator + background model alone, one core",
            f"{gen:.0f} frames/s ({gen / fw:.1f}x what training consumes)",
            "> 1",
        ),
    ]
    for b in (1, 8):
        eager_ms, ort_ms = lat[f"torch{b}"], lat[f"ort{b}"]
        rows.append(
            (
                f"latency batch {b} (128x128): PyTorch eager / ONNX Runtime",
                f"{eager_ms:.1f} ms / {ort_ms:.1f} ms ({eager_ms / ort_ms:.1f}x)",
                "ORT faster",
            )
        )
    if stream is not None:
        cnn, mog2, shape = stream
        rows.append(
            (
                f"streaming {shape[1]}x{shape[0]} real frames (decode, background, network, mask): "
                "runtime / MOG2",
                f"{cnn:.0f} / {mog2:.0f} frames/s",
                ">= 60",
            )
        )
    names = list(scores)
    per_cat = "| category | " + " | ".join(names) + " |\n| --- |" + " --- |" * len(names) + "\n"
    for c in (*CATEGORIES, None):
        key = f"f_measure_{c}" if c else "f_measure"
        cells = [f"{scores[n].get(key, float('nan')):.3f}" for n in names]
        per_cat += f"| {c or '**overall**'} | " + " | ".join(cells) + " |\n"
    fps = " | ".join(f"{scores[n]['fps']:.0f}" for n in names)
    per_cat += f"| frames/s (eval loop, 128x128) | {fps} |\n"
    real_md = ""
    if real:
        real_md = "\n\nReal video with ground truth (`eval.py task=bgs ... data=cdnet data.root=" + (
            "../shared/data/bgs/wallflower_wavingtrees`: Wallflower WavingTrees, one hand-labelled frame, "
            "waving trees behind a walking man; false alarms: the share of pixels marked over frames "
            f"{EMPTY_FRAMES[0]}-{EMPTY_FRAMES[1]}, where nothing moves but the trees):\n\n"
            "| method | F | recall | precision | false alarms, empty frames |\n"
            "| --- | --- | --- | --- | --- |\n"
        )
        for n, m in real.items():
            real_md += (
                f"| {n} | {m['f_measure']:.3f} | {m['recall']:.3f} | {m['precision']:.3f} | "
                f"{100 * m['alarms']:.2f}% |\n"
            )
    md = f"""## Background subtraction (procedural CDnet-style videos, U-Net on frame + backgrounds)

Command: `.venv/bin/python -m benchmarks.bgs` — {time.strftime("%Y-%m-%d")}, {machine()}.

{table(rows)}

F-measure per category on the procedural test videos (CDnet rules: per video, per category, then the
mean of the categories), every method through `eval.py task=bgs` on the same frames:

{per_cat}{real_md}"""
    print(md)
    write_section("bgs", md)


if __name__ == "__main__":
    main()
