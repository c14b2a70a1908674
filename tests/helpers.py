"""Run the real entry points in a subprocess, with outputs under a temp dir."""

import json
import os
import signal as signal_module
import subprocess
import sys
from pathlib import Path

import lightning as L

REPO_ROOT = Path(__file__).resolve().parents[1]


def run_entry(
    script: str, *overrides: str, root: Path, check: bool = True, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess:
    """`python <script> overrides...` with PROJECT_ROOT=root, so `outputs/` lands in the temp dir; `env`
    adds to the environment (e.g. a scheduler's variables)."""
    env = dict(os.environ, PROJECT_ROOT=str(root), PYTHONUNBUFFERED="1", **(env or {}))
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


class SigtermAtStep(L.Callback):
    """Sends this process a signal (SIGTERM) at a given step, as a cluster scheduler or `kill` would."""

    def __init__(self, step: int, signal: str = "SIGTERM") -> None:
        self.step = step
        self.signum = getattr(signal_module, signal)

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx) -> None:
        if trainer.global_step == self.step:
            os.kill(os.getpid(), self.signum)
