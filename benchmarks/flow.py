"""Optical flow benchmarks, each measured in this one run (compare ratios; shared machines vary).

    .venv/bin/python -m benchmarks.flow      # ~50 minutes on 2 CPU cores
    .venv/bin/python -m benchmarks.flow quick  # a minute: every step on a few pairs, nothing written

1. The default `python train.py task=flow` (PWC-Net-lite): wall time, EPE metrics on the procedural test
   split, val EPE over time; training FLOPs per pair and the share of this machine's bf16 matmul peak.
2. `model=flownet_s` with the same wall-time budget (its training pairs scaled by its measured speed).
3. OpenCV DIS (fast, medium) and Farneback scored by `eval.py task=flow method=...` on the same pairs.
4. A real pair with ground truth that needs no download: scikit-image's Middlebury stereo pair
   (motorcycle; horizontal flow = -disparity from the left to the right view), at full, 1/2 and 1/4 size,
   for every method (bench extra: scikit-image).
5. ONNX Runtime against PyTorch eager at batch 1; the generator's pairs/s against what training takes;
   the framework's training loop against a plain PyTorch loop.
"""

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf
from PIL import Image

from benchmarks.common import (
    REPO,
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
from cvnets.classical.flow import make_method
from cvnets.data.flow import ProceduralFlowDataset
from cvnets.metrics.flow import per_image
from cvnets.runtime import load_model
from cvnets.runtime.flow import estimate
from cvnets.tasks.flow import FlowTask, multiscale_loss

METHODS = ("dis_fast", "dis_medium", "farneback")
STEPS = 30
DATA = OmegaConf.load(REPO / "configs/data/flow_pairs.yaml")  # the default run's data
SIZE = tuple(DATA["image_size"])


def eval_method(tmp: Path, method: str, *overrides: str) -> dict:
    out = tmp / f"eval_{method}.json"
    subprocess.run(
        [sys.executable, str(REPO / "eval.py"), "task=flow", f"method={method}", f"metrics_file={out}",
         f"hydra.run.dir={tmp}/eval_{method}", *overrides],
        check=True,
        cwd=REPO,
    )  # fmt: skip
    return json.loads(out.read_text())


def stereo_pair(scale: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """scikit-image's motorcycle stereo pair as a flow pair: left -> right, u = -disparity, v = 0."""
    from skimage import data

    left, right, disparity = data.stereo_motorcycle()
    valid = np.isfinite(disparity) & (disparity > 0)
    flow = np.stack([-np.where(valid, disparity, 0), np.zeros_like(disparity)], 2).astype(np.float32)
    if scale != 1:
        h, w = round(left.shape[0] * scale), round(left.shape[1] * scale)
        resize = lambda a: np.asarray(Image.fromarray(a).resize((w, h), Image.BILINEAR))  # noqa: E731
        left, right = resize(left), resize(right)
        flow = np.stack(
            [np.asarray(Image.fromarray(flow[..., k]).resize((w, h), Image.NEAREST)) for k in (0, 1)], 2
        )
        flow *= scale
        valid = np.asarray(Image.fromarray(valid.astype(np.uint8)).resize((w, h), Image.NEAREST)) > 0
    return left, right, flow, valid


def real_pair_rows(models: dict[str, Path], scales=(1.0, 0.5, 0.25)) -> list[tuple[str, str, str]]:
    """EPE / Fl-all of every method on the stereo pair at each scale (1/4: motions up to 15 px, the
    training range)."""
    try:
        import skimage  # noqa: F401
    except ImportError:
        return [
            ("real pair (scikit-image stereo)", "not run: scikit-image missing (pip install -e .[bench])", "")
        ]
    rows = []
    for scale in scales:
        a, b, gt, valid = stereo_pair(scale)
        results = {}
        for name, path in models.items():
            model = load_model(path)
            results[name] = estimate(model, a, b)["flow"]
        for name in METHODS:
            results[name] = make_method(name)(a, b)
        t = lambda f: torch.from_numpy(np.ascontiguousarray(f.transpose(2, 0, 1)))[None]  # noqa: E731
        zero = np.zeros_like(gt)
        cells = []
        for name, flow in [*results.items(), ("zero flow", zero)]:
            m = per_image(t(flow), t(gt), torch.from_numpy(valid)[None])
            cells.append(f"{name} {float(m['epe'][0]):.2f} ({float(m['fl_all'][0]):.0%})")
        h, w = a.shape[:2]
        rows.append(
            (
                f"real stereo pair (skimage motorcycle, {w}x{h}, horizontal motion up to "
                f"{np.abs(gt).max():.0f} px): EPE (Fl-all)",
                ", ".join(cells),
                "beat Farneback, approach DIS",
            )
        )
    return rows


def main(quick: bool = False) -> None:
    """`quick`: every step on a few pairs, to check the script; its numbers mean nothing, none written."""
    tmp = Path(tempfile.mkdtemp(prefix="cvnets-bench-flow-"))
    few = ("debug=smoke", "data.test.size=8") if quick else ()
    pwc = timed_run("task=flow", "pwc_lite", tmp, *few)

    # Speeds: the generator alone, each model's training step through the framework, a plain loop.
    task = FlowTask.from_checkpoint(pwc["dir"] / "checkpoints" / "best.ckpt")
    train = ProceduralFlowDataset(4000, "train", image_size=SIZE)
    start = time.perf_counter()
    for i in range(100):
        train[i]
    generator = 100 / (time.perf_counter() - start)
    batch = 8
    # FlowNetS's budget is the ratio of the two training speeds (as trained, bf16 where the config asks):
    # measured alternately, best of two each, so that a slow minute of a shared machine does not fall on
    # one model alone (on 12-24 one measurement read the default at 7 pairs/s where it had trained at 10).
    fns_task = _flownet_task(tmp)
    fw = fns_speed = 0.0
    for _ in range(2):
        fw = max(fw, framework_throughput(task, train, batch, STEPS, 0, tmp, precision=trained_precision()))
        fns_speed = max(
            fns_speed,
            framework_throughput(fns_task, train, batch, STEPS, 0, tmp, precision=trained_precision()),
        )
    plain = plain_loop(task, train, batch, STEPS)
    a, b = (torch.stack([train[i][0][k] for i in range(batch)]) for k in (0, 1))
    flow = torch.stack([train[i][1] for i in range(batch)])
    valid = torch.ones(batch, *SIZE, dtype=torch.bool)

    def step() -> None:
        with cpu_autocast(trained_precision()):
            preds = task.net.train().predictions(a, b)
        multiscale_loss(preds, flow, valid, list(task.hparams.loss_weights), False).backward()

    flops = counted_flops(step, task) / batch
    peak32, peak16, precision, peak = cpu_peaks()

    fns_cfg = ("model=flownet_s",)
    # the default's whole schedule scaled by the speed ratio: every stage of data.train.progressive too
    scale = fns_speed / fw
    stages = [[round(n * scale), list(size)] for n, size in DATA["train"].get("progressive") or ()]
    pairs = round(DATA["train"]["size"] * scale)
    coarse = ", coarse to fine as the default" if stages else ""
    budget = (
        f"data.train.size={pairs}",
        f"data.train.progressive={stages or 'null'}",
    )
    fns = or_failure(lambda: timed_run("task=flow", "flownet_s", tmp, *fns_cfg, *budget, *few))

    classical = {name: or_failure(lambda name=name: eval_method(tmp, name, *few)) for name in METHODS}

    task = task.eval().to(memory_format=torch.contiguous_format)
    one = (a[:1], b[:1])
    with torch.inference_mode():
        eager = 1e3 * median_time(lambda: task(*one), 30)
    session_model = load_model(pwc["dir"] / "model.onnx")
    feed = {"image1": one[0].numpy(), "image2": one[1].numpy()}
    onnx_ms = 1e3 * median_time(lambda: session_model.run(feed), 30)

    def metrics_row(name: str, m: dict | str) -> tuple[str, str, str]:
        keys = ("epe", "px1", "px3", "px5", "fl_all", "epe_noc", "epe_occ")
        return (
            f"{name}: " + " / ".join(keys) + " / pairs/s",
            m
            if isinstance(m, str)
            else " / ".join(f"{m[k]:.3f}" for k in keys) + f" / {m['pairs_per_second']:.0f}",
            "",
        )

    m = pwc["test"]
    curve = ", ".join(f"{v['seconds']:.0f}: {v['val/epe']:.2f}" for v in pwc["curve"])
    achieved = f"{flops * fw / 1e9:.0f} GFLOP/s / {peak16 / 1e9:.0f} ({peak32 / 1e9:.0f}) GFLOP/s"
    onnx_models = {"PWC-Net-lite": pwc["dir"] / "model.onnx"}
    if isinstance(fns, dict):
        onnx_models["FlowNetS"] = fns["dir"] / "model.onnx"
    rows = [
        ("default `train.py task=flow` (PWC-Net-lite): wall time (train, test, export)",
         f"{pwc['wall']:.0f} s", "<= 1200 s"),
        (f"test EPE (procedural test split, {DATA['test']['size']} pairs {SIZE[1]}x{SIZE[0]})",
         f"{m['epe']:.3f} px", "<= 1.0, below DIS"),
        metrics_row("PWC-Net-lite (default)", m),
        ("val EPE over time (s: px)", curve, ""),
        (f"`model=flownet_s`, same budget ({pairs} pairs{coarse}): wall time / test EPE",
         fns if isinstance(fns, str) else f"{fns['wall']:.0f} s / {fns['test']['epe']:.3f} px", ""),
        metrics_row("FlowNetS", fns if isinstance(fns, str) else fns["test"]),
        *(metrics_row(f"OpenCV {name}", classical[name]) for name in METHODS),
        *real_pair_rows(onnx_models),
        ("training: FLOPs per pair (fwd + bwd) / framework / plain PyTorch loop",
         f"{flops / 1e9:.2f} GFLOP / {fw:.0f} / {plain:.0f} pairs/s ({fw / plain:.0%})", ""),
        ("achieved FLOP/s / measured matmul peak bf16 (fp32)",
         f"{achieved} = {flops * fw / peak:.1%} of the peak at {precision}", ""),
        ("generator (one process) / training consumption (pairs/s)", f"{generator:.0f} / {fw:.0f}", ""),
        ("FlowNetS training speed (pairs/s, framework)", f"{fns_speed:.0f}", ""),
        (f"latency batch 1 ({SIZE[1]}x{SIZE[0]}): PyTorch eager / ONNX Runtime",
         f"{eager:.1f} ms / {onnx_ms:.1f} ms ({eager / onnx_ms:.1f}x)", "ORT faster"),
    ]  # fmt: skip
    md = f"""## Optical flow (procedural layered pairs, PWC-Net-lite and FlowNetS)

Command: `.venv/bin/python -m benchmarks.flow` — {time.strftime("%Y-%m-%d")}, {machine()}.

{table(rows)}
"""
    print(md)
    if not quick:
        write_section("flow", md)


def _flownet_task(tmp: Path) -> FlowTask:
    """A FlowNetS task as the default config builds it (for its training speed)."""
    from hydra import compose, initialize_config_dir

    from cvnets.pipeline import build_datamodule, build_task, data_shape

    with initialize_config_dir(str(REPO / "configs"), version_base="1.3"):
        cfg = compose("train", overrides=["task=flow", "model=flownet_s", f"hydra.run.dir={tmp}/x"])
    return build_task(cfg, **data_shape(build_datamodule(cfg)))


def plain_loop(task: FlowTask, dataset, batch: int, steps: int) -> float:
    """The loop a PyTorch user writes by hand around the same network, loss, optimizer and schedule."""
    torch.manual_seed(0)
    net = task.net.train().to(memory_format=torch.channels_last)
    hp = task.hparams
    opt = torch.optim.AdamW(net.parameters(), **{k: v for k, v in hp.optimizer.items() if k != "_target_"})
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=hp.optimizer["lr"], total_steps=steps)
    loader = torch.utils.data.DataLoader(dataset, batch_size=batch, shuffle=True)
    start = time.perf_counter()
    for i, ((a, b), flow, valid, _, _) in enumerate(loader):
        if i == steps:
            break
        cl = torch.channels_last
        with cpu_autocast(trained_precision()):
            preds = net.predictions(a.contiguous(memory_format=cl), b.contiguous(memory_format=cl))
        loss = multiscale_loss(preds, flow, valid, list(hp.loss_weights), False)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
        opt.step()
        sched.step()
    return steps * batch / (time.perf_counter() - start)


if __name__ == "__main__":
    sys.exit(main(quick=sys.argv[1:2] == ["quick"]))
