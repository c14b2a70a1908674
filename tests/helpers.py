"""Run the real entry points in a subprocess, with outputs under a temp dir."""

import json
import os
import subprocess
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]


def run_entry(script: str, *overrides: str, root: Path, check: bool = True) -> subprocess.CompletedProcess:
    """`python <script> overrides...` with PROJECT_ROOT=root, so `outputs/` lands in the temp dir."""
    env = dict(os.environ, PROJECT_ROOT=str(root), PYTHONUNBUFFERED="1")
    proc = subprocess.run(
        [sys.executable, str(REPO_ROOT / script), *overrides],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    if check and proc.returncode != 0:
        raise AssertionError(
            f"{script} {overrides} failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-5000:]}"
        )
    return proc


def metrics(run_dir: Path) -> dict[str, float]:
    return json.loads((run_dir / "metrics.json").read_text())


SMOKE = ("debug=smoke",)
