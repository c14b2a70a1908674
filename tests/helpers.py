"""Run the real entry points in their own processes, with outputs under a temp dir."""

import atexit
import json
import os
import shutil
import signal as signal_module
import subprocess
import sys
import tempfile
from pathlib import Path

import lightning as L

REPO_ROOT = Path(__file__).resolve().parents[1]


def run_entry(
    script: str, *overrides: str, root: Path, check: bool = True, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess:
    """`python <script> overrides...` with PROJECT_ROOT=root, so `outputs/` lands in the temp dir; `env`
    adds to the environment (e.g. a scheduler's variables). On Linux it runs in a fork of a warm interpreter
    (zygote.py) unless CVNETS_TESTS_COLD=1; elsewhere fork is missing (Windows) or unsafe (macOS)."""
    env = dict(os.environ, PROJECT_ROOT=str(root), PYTHONUNBUFFERED="1", **(env or {}))
    argv = [str(REPO_ROOT / script), *overrides]
    if sys.platform != "linux" or os.environ.get("CVNETS_TESTS_COLD") == "1":
        proc = subprocess.run(
            [sys.executable, *argv], cwd=root, env=env, capture_output=True, text=True, timeout=TIMEOUT
        )
    else:
        proc = _Zygote.get().run(argv, root, env)
    if check and proc.returncode != 0:
        raise AssertionError(
            f"{script} {overrides} failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-5000:]}"
        )
    return proc


TIMEOUT = 600  # seconds for one entry-point run


class _Zygote:
    """This test process's warm interpreter (tests/zygote.py), started at its first use."""

    _instance: "_Zygote | None" = None

    @classmethod
    def get(cls) -> "_Zygote":
        if cls._instance is None or cls._instance.proc.poll() is not None:
            cls._instance = cls()
        return cls._instance

    def __init__(self) -> None:
        self.dir = Path(tempfile.mkdtemp(prefix="cvnets-zygote-"))
        self.log = open(self.dir / "zygote.log", "w")  # noqa: SIM115 - open for the process's life
        self.proc = subprocess.Popen(
            [sys.executable, str(Path(__file__).with_name("zygote.py"))],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self.log,
            text=True,
        )
        self.runs = 0
        atexit.register(self.close)

    def close(self) -> None:
        self.proc.stdin.close()  # the zygote ends at the end of its input
        self.proc.wait(timeout=60)
        self.log.close()
        shutil.rmtree(self.dir, ignore_errors=True)

    def run(self, argv: list[str], cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess:
        self.runs += 1
        out, err = self.dir / f"{self.runs}.out", self.dir / f"{self.runs}.err"
        request = {"argv": argv, "cwd": str(cwd), "env": env, "stdout": str(out), "stderr": str(err)}
        self.proc.stdin.write(json.dumps({**request, "timeout": TIMEOUT}) + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            log = (self.dir / "zygote.log").read_text()[-3000:]
            raise RuntimeError(f"the test zygote died; its log:\n{log}")
        reply = json.loads(line)
        if reply["timed_out"]:
            raise subprocess.TimeoutExpired(argv, TIMEOUT)
        stdout, stderr = out.read_text(errors="replace"), err.read_text(errors="replace")
        out.unlink()
        err.unlink()
        return subprocess.CompletedProcess([sys.executable, *argv], reply["returncode"], stdout, stderr)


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
