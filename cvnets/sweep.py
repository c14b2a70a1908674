"""Sweep summaries: one table of every run of a multirun (its overrides, the objective the sweeper saw and
its test metrics) as CSV and Markdown, and a plot of the objective against each swept value.

Written at the end of every `python train.py -m ...` (the Hydra callback in configs/hydra/default.yaml),
or again later with `python -m cvnets.sweep SWEEP_DIR`.
"""

import csv
import json
import math
import sys
from pathlib import Path
from typing import Any

import yaml
from hydra.experimental.callback import Callback
from PIL import Image, ImageDraw

OBJECTIVE_FILE = "objective.json"  # what train() returned to the sweeper: the best validation headline


class SweepSummary(Callback):
    """Hydra callback: summarize the sweep dir once every job of a multirun has finished."""

    def on_multirun_end(self, config: Any, **kwargs: Any) -> None:
        paths = write_summary(Path(config.hydra.sweep.dir))
        if paths:
            print(f"sweep summary: {', '.join(str(p) for p in paths)}")


def _value(text: str) -> Any:
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def collect(sweep_dir: Path) -> tuple[list[dict[str, Any]], list[str], str]:
    """One row per run dir of the sweep (run, swept values, objective, test metrics); the swept keys;
    whether the objective is maximized or minimized (`max`, `min`)."""
    rows, swept, mode = [], [], "max"
    runs = [p.parent.parent for p in sweep_dir.glob("*/.hydra/overrides.yaml")]
    for run in sorted(runs, key=lambda p: (len(p.name), p.name)):
        row: dict[str, Any] = {"run": run.name}
        for override in yaml.safe_load((run / ".hydra/overrides.yaml").read_text()) or []:
            key, _, value = override.lstrip("+~").partition("=")
            if key.startswith("hydra.") or key == "hparams_search":
                continue
            row[key] = _value(value)
            if key not in swept:
                swept.append(key)
        objective = run / OBJECTIVE_FILE  # written once fit has ended
        if objective.is_file():
            found = json.loads(objective.read_text())
            row[found["metric"]], mode = found["value"], found["mode"]
        row["status"] = "finished" if objective.is_file() else "failed"
        metrics = run / "metrics.json"
        if metrics.is_file():
            row.update({f"test/{k}": v for k, v in json.loads(metrics.read_text()).items()})
        rows.append(row)
    return rows, swept, mode


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return "" if value is None else str(value)


def write_summary(sweep_dir: Path) -> list[Path]:
    """summary.csv, summary.md and summary.png in the sweep dir; nothing when it holds no runs."""
    rows, swept, mode = collect(sweep_dir)
    if not rows:
        return []
    columns: list[str] = []
    for row in rows:
        columns += [k for k in row if k not in columns]
    objective = next((c for c in columns if c.startswith("val/")), None)
    # run, swept values, objective, status, then the test metrics in name order
    varied = [k for k in swept if len({str(r.get(k)) for r in rows}) > 1] or swept
    fixed = {k: rows[0].get(k) for k in swept if k not in varied}
    first = ["run", *varied, *([objective] if objective else []), "status"]
    columns = first + sorted(c for c in columns if c not in first and c not in fixed)
    with open(sweep_dir / "summary.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    lines = [f"Sweep {sweep_dir.name}: {len(rows)} runs", ""]
    if fixed:
        lines += ["Same in every run: " + ", ".join(f"`{k}={_fmt(v)}`" for k, v in fixed.items()), ""]
    lines += ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(_fmt(r.get(c)) for c in columns) + " |" for r in rows]
    (sweep_dir / "summary.md").write_text("\n".join(lines) + "\n")
    paths = [sweep_dir / "summary.csv", sweep_dir / "summary.md"]
    if objective and swept:
        plot_objective(rows, varied, objective, mode).save(sweep_dir / "summary.png")
        paths.append(sweep_dir / "summary.png")
    return paths


def plot_objective(
    rows: list[dict[str, Any]], swept: list[str], objective: str, mode: str, size: int = 260
) -> Image.Image:
    """One panel per swept key: the objective of each run against that run's value (log axis where the
    values are positive and span more than 10x; categories in order of appearance)."""
    done = [r for r in rows if isinstance(r.get(objective), int | float)]
    ys = [float(r[objective]) for r in done]
    lo, hi = (min(ys), max(ys)) if ys else (0.0, 1.0)
    hi = hi if hi > lo else lo + 1.0
    margin, gap = 44, 20
    img = Image.new("RGB", (len(swept) * (size + margin + gap) + gap, size + margin + 30), "white")
    draw = ImageDraw.Draw(img)
    for k, key in enumerate(swept):
        x0, y0 = gap + k * (size + margin + gap) + margin, 20
        draw.rectangle((x0, y0, x0 + size, y0 + size), outline="black")
        draw.text((x0, 4), f"{objective} vs {key}", fill="black")
        draw.text((4, y0), f"{hi:.3g}", fill="black")
        draw.text((4, y0 + size - 10), f"{lo:.3g}", fill="black")
        values = [r.get(key) for r in done]
        numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
        if numeric and values:
            log = min(values) > 0 and max(values) > 10 * min(values)
            t = [math.log10(v) if log else float(v) for v in values]
            t_lo, t_hi = min(t), max(t)
            pos = [(v - t_lo) / (t_hi - t_lo) if t_hi > t_lo else 0.5 for v in t]
            draw.text((x0, y0 + size + 4), f"{min(values):.3g}", fill="black")
            draw.text(
                (x0 + size - 40, y0 + size + 4), f"{max(values):.3g}{' (log)' if log else ''}", fill="black"
            )
        else:
            cats = list(dict.fromkeys(str(v) for v in values))
            pos = [(cats.index(str(v)) + 0.5) / len(cats) for v in values]
            for i, c in enumerate(cats):
                draw.text((x0 + (i + 0.5) / len(cats) * size - 10, y0 + size + 4), c[:10], fill="black")
        best = max(ys) if mode == "max" else min(ys)
        for p, y in zip(pos, ys, strict=True):
            cx, cy = x0 + 6 + p * (size - 12), y0 + 6 + (1 - (y - lo) / (hi - lo)) * (size - 12)
            colour = (220, 40, 40) if y == best else (40, 90, 200)
            draw.ellipse((cx - 4, cy - 4, cx + 4, cy + 4), fill=colour)
    return img


if __name__ == "__main__":
    if len(sys.argv) != 2 or not Path(sys.argv[1]).is_dir():
        sys.exit("usage: python -m cvnets.sweep SWEEP_DIR")
    for path in write_summary(Path(sys.argv[1])):
        print(path)
