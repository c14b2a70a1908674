"""Scale-out benchmarks, measured in this one run (timings on shared machines vary: compare ratios).

    .venv/bin/python -m benchmarks.scale_out            # ~5 minutes on 2 CPU cores
    .venv/bin/python -m benchmarks.scale_out --paper    # part 2 alone (a minute)

1. The default classification run as one process with 2 threads against 2 DDP processes with 1 thread
   each (`trainer=ddp trainer.devices=2`): the same model, data, schedule and global batch (128 = 2 x 64),
   samples/s and time to the same validation accuracy, with the test accuracy each reaches.
2. On paper, from numbers measured here: each task's default model, its parameters and so the bytes a
   data-parallel step all-reduces (fp32 gradients), its training FLOPs per sample (torch's FLOP counter on
   a forward, x3 for forward + backward), and the step time and scaling efficiency to expect on 8 GPUs
   over NVLink and over 10 and 100 Gbit Ethernet (formula and assumptions in the section written).
"""

import json
import os
import sys
import tempfile
from pathlib import Path

from benchmarks.common import default_task, forward_flops, machine, timed_run, write_section

TARGET = 0.98  # val accuracy both runs must reach
TASKS = ("classification", "segmentation", "bgs", "detection", "flow")
GPUS = 8
SUSTAINED = 100e12  # FLOP/s a GPU sustains on these small convnets in bf16 (assumption, ~10% of H100 peak)
LINKS = {  # all-reduce bus bandwidth (bytes/s) and per-hop latency (s)
    "NVLink (one 8-GPU node)": (300e9, 5e-6),
    "100 Gbit Ethernet (8 nodes x 1 GPU)": (12.5e9 * 0.9, 30e-6),
    "10 Gbit Ethernet (8 nodes x 1 GPU)": (1.25e9 * 0.9, 50e-6),
}


def ddp_against_one_process(tmp: Path) -> tuple[dict, dict]:
    runs = {}
    for name, threads, overrides in (
        ("1 process x 2 threads", "2", ()),
        ("2 DDP processes x 1 thread", "1", ("trainer=ddp", "trainer.accelerator=cpu", "trainer.devices=2",
                                             "data.batch_size=64")),
    ):  # fmt: skip
        os.environ["OMP_NUM_THREADS"] = threads
        runs[name] = timed_run("task=classification", name.replace(" ", "_"), tmp, *overrides)
    os.environ.pop("OMP_NUM_THREADS")
    return runs


def _time_to(curve: list[dict], key: str, target: float) -> float | None:
    return next((row["seconds"] for row in curve if row.get(key, 0) >= target), None)


def model_costs() -> list[dict]:
    """Per task's default config: parameters, gradient bytes per step, training FLOPs per sample, batch."""
    rows = []
    for task_name in TASKS:
        cfg, datamodule, task = default_task(task_name, "data.num_workers=0")
        params = sum(p.numel() for p in task.parameters() if p.requires_grad)
        rows.append(
            {
                "task": task_name,
                "model": cfg.model._target_.rsplit(".", 1)[-1],
                "params": params,
                "grad_bytes": 4 * params,
                "train_flops": 3 * forward_flops(task, datamodule),
                "batch": int(cfg.data.batch_size),
            }
        )
    return rows


def scaling(row: dict) -> dict[str, tuple[float, float, float]]:
    """Per link: (all-reduce ms, efficiency without overlap, with full overlap), default batch per GPU."""
    compute = row["train_flops"] * row["batch"] / SUSTAINED
    out = {}
    for link, (bandwidth, alpha) in LINKS.items():
        comm = 2 * (GPUS - 1) / GPUS * row["grad_bytes"] / bandwidth + 2 * (GPUS - 1) * alpha
        out[link] = (1e3 * comm, compute / (compute + comm), compute / max(compute, comm))
    return out


def measured_section(runs: dict) -> str:
    lines = [
        f"Machine: {machine()}. Command: `.venv/bin/python -m benchmarks.scale_out`.",
        "",
        "Same model, data, one-cycle schedule and global batch (128 = 2 x 64 under DDP); gloo all-reduce.",
        "",
        f"| run | wall (s) | train samples/s | time to val accuracy {TARGET} (s) | best val accuracy "
        "| test accuracy |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    speeds = []
    for name, r in runs.items():
        last = r["curve"][-1]
        speeds.append(last["step"] * 128 / last["seconds"])
        reach = _time_to(r["curve"], "val/accuracy", TARGET)
        best = max(row["val/accuracy"] for row in r["curve"])
        lines.append(
            f"| {name} | {r['wall']:.0f} | {speeds[-1]:.0f} | {reach if reach is None else f'{reach:.0f}'} "
            f"| {best:.4f} | {r['test']['accuracy']:.4f} |"
        )
    lines += [
        "",
        f"Two DDP processes train at {speeds[1] / speeds[0]:.2f}x the samples/s of one process with both "
        "cores "
        "(samples/s over the fit, validations included). On one machine DDP splits the same cores and adds "
        "an all-reduce per step: it pays across machines or GPUs, not here.",
    ]
    return "## Scale-out: one process against two DDP processes (default classification run)\n\n" + "\n".join(
        lines
    )


def paper_section(costs: list[dict]) -> str:
    ethernet = "100 Gbit Ethernet (8 nodes x 1 GPU)"
    lines = [
        f"Measured here: parameters and FLOPs of each default model ({machine()}). Command: "
        "`.venv/bin/python -m benchmarks.scale_out --paper`.",
        "",
        "Per step, data-parallel training all-reduces every gradient: `G = 4 bytes x parameters` (fp32 "
        "gradients, also under bf16 autocast). A ring all-reduce over N GPUs moves `2 (N-1)/N x G` bytes "
        "through each link and takes `t_ar = 2 (N-1)/N x G / B + 2 (N-1) x a` (bus bandwidth B, per-hop "
        "latency a). A step computes `t_c = 3 x F x b / R` (F forward FLOPs per sample, counted here; b "
        f"the default batch per GPU; R = {SUSTAINED / 1e12:.0f} TFLOP/s sustained, an assumption: about 10% "
        "of an H100's dense bf16 peak). Efficiency without overlap `t_c / (t_c + t_ar)`; with DDP's bucketed "
        "overlap of all-reduce and backward at best `t_c / max(t_c, t_ar)`. Links: NVLink at 300 GB/s bus "
        "bandwidth (H100 SXM: 900 GB/s NVLink in total per GPU), a = 5 us; 100 and 10 Gbit Ethernet at 90% "
        "of line rate, a = 30 and 50 us. The last column is the batch per GPU at which `t_c = 4 t_ar` over "
        "100 Gbit Ethernet (80% without overlap): `b = 4 t_ar R / (3 F)`.",
        "",
        "| task | model | params | all-reduce per step | train GFLOP per sample | batch | t_c (ms) |"
        + "".join(f" {link}: t_ar (ms), efficiency |" for link in LINKS)
        + " batch per GPU for 80% over 100 GbE |",
        "| --- | --- | --- | --- | --- | --- | --- |" + " --- |" * (len(LINKS) + 1),
    ]
    for row in costs:
        compute_ms = 1e3 * row["train_flops"] * row["batch"] / SUSTAINED
        links = scaling(row)
        cells = [f" {ms:.2f}, {lo:.0%} (overlap {hi:.0%}) |" for ms, lo, hi in links.values()]
        b80 = 4 * links[ethernet][0] / 1e3 * SUSTAINED / row["train_flops"]
        lines.append(
            f"| {row['task']} | {row['model']} | {row['params'] / 1e6:.2f} M "
            f"| {row['grad_bytes'] / 1e6:.1f} MB "
            f"| {row['train_flops'] / 1e9:.3f} | {row['batch']} | {compute_ms:.2f} |"
            + "".join(cells)
            + f" {b80:.0f} |"
        )
    lines += [
        "",
        "Caveat: at these batch sizes a GPU step of such small models is bound by kernel launches (a few ms "
        "for the hundreds of kernels of a forward and backward) more than by FLOPs, so the real t_c is "
        "larger than the FLOP-based one above and the real efficiencies higher; the all-reduce volumes and "
        "the formula hold as they are.",
    ]
    return "## Scale-out on paper: gradient all-reduce and 8-GPU scaling\n\n" + "\n".join(lines)


def main(argv: list[str]) -> None:
    if "--paper" not in argv:
        with tempfile.TemporaryDirectory() as d:
            write_section("scale_out", measured_section(ddp_against_one_process(Path(d))))
    costs = model_costs()
    write_section("scale_out_paper", paper_section(costs))
    print(json.dumps(costs, indent=2))


if __name__ == "__main__":
    main(sys.argv[1:])
