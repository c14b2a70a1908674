"""Set up the environment and run a job: `python run.py train [overrides]` or `python run.py test`.

Creates `.venv` in the repository when it is missing, (re)installs the project into it when
pyproject.toml changed, then runs the job with that interpreter. Needs only Python 3.11 and pip.
"""

import hashlib
import os
import subprocess
import sys
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
PYTHON = VENV / ("Scripts/python.exe" if os.name == "nt" else "bin/python")
STAMP = VENV / ".cvnets-installed"


def ensure_venv() -> None:
    """Create .venv when missing; install the project (editable, with dev tools) when its spec changed."""
    if not PYTHON.exists():
        print(f"creating {VENV}", flush=True)
        venv.create(VENV, with_pip=True)
    spec = hashlib.sha256((ROOT / "pyproject.toml").read_bytes()).hexdigest()
    if STAMP.exists() and STAMP.read_text() == spec:
        return
    print("installing cvnets and its dependencies into .venv", flush=True)
    subprocess.run([str(PYTHON), "-m", "pip", "install", "-q", "-e", f"{ROOT}[dev]"], check=True)
    STAMP.write_text(spec)


def run(*cmd: str) -> int:
    return subprocess.run([str(PYTHON), *cmd], cwd=ROOT).returncode


def main(argv: list[str]) -> int:
    jobs = {"train", "test"}
    if not argv or argv[0] not in jobs:
        print(f"usage: python run.py {{{'|'.join(sorted(jobs))}}} [args ...]", file=sys.stderr)
        return 2
    ensure_venv()
    job, args = argv[0], argv[1:]
    if job == "train":
        return run("train.py", *args)
    for step in (["-m", "ruff", "check", "."], ["-m", "ruff", "format", "--check", "."]):
        if code := run(*step):
            return code
    return run("-m", "pytest", *args)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
