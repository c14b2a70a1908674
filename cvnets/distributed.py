"""What a run on several processes needs beyond Lightning's strategies: one run dir that every process
of a launch names alike, a DDP strategy that fails instead of hanging, data split exactly by rank, the
checkpoint a requeued job resumes from, and sweep jobs that start their own DDP ranks.

Launchers: Lightning's own (`trainer.devices=N`: it starts the other ranks with this run's dir; nodes
started by hand with NODE_RANK need a common hydra.run.dir), torchrun (every process composes its own
config, so the dir comes from the rendezvous id) and SLURM (`srun`: from the job id, which a requeued job
keeps, so it resumes in the same dir).
"""

import logging
import os
import sys
from datetime import datetime, timedelta
from pathlib import Path
from typing import Any

from cvnets.errors import ConfigError

_INTERACTIVE_SLURM_JOBS = ("bash", "interactive")  # as Lightning's SLURMEnvironment tells them apart


def in_slurm_job() -> bool:
    """A batch job's task (sbatch/srun), not an interactive allocation where runs should stay separate."""
    return "SLURM_NTASKS" in os.environ and os.environ.get("SLURM_JOB_NAME") not in _INTERACTIVE_SLURM_JOBS


def run_name() -> str:
    """The run dir's name, the same in every process of one launch.

    - SLURM batch job: `slurm<job id>[_<array task>]` (a requeued job keeps its id, so it finds its dir);
    - torchrun with several processes: `torchrun-<rdzv id>` (`--standalone` makes a random one; with a
      static rendezvous pass `--rdzv-id=NAME`, the same on every node);
    - otherwise the launch time, `<date>_<time>`.
    """
    if in_slurm_job() and "SLURM_JOB_ID" in os.environ:
        array = os.environ.get("SLURM_ARRAY_JOB_ID")
        if array:
            return f"slurm{array}_{os.environ.get('SLURM_ARRAY_TASK_ID', '0')}"
        return f"slurm{os.environ['SLURM_JOB_ID']}"
    if _torchrun_ranks():
        run_id = os.environ["TORCHELASTIC_RUN_ID"]
        if run_id in ("", "none"):
            raise ConfigError(_NO_RUN_ID)
        return f"torchrun-{run_id}"
    return datetime.now().strftime("%Y-%m-%d_%H-%M-%S")


_NO_RUN_ID = (
    "torchrun with a static rendezvous gives its processes no common run name: pass --rdzv-id=NAME "
    "(the same on every node) or hydra.run.dir=DIR (a dir every node sees)"
)


def _torchrun_ranks() -> bool:
    return int(os.environ.get("WORLD_SIZE", "1")) > 1 and "TORCHELASTIC_RUN_ID" in os.environ


def _user_started_node() -> int | None:
    """The node rank of a node process a user started for Lightning's own launcher (NODE_RANK set by
    hand on every node, before Lightning sets LOCAL_RANK for the ranks it starts)."""
    if "NODE_RANK" in os.environ and "LOCAL_RANK" not in os.environ and launched_rank() is None:
        return int(os.environ["NODE_RANK"])
    return None


def check_launch(argv: list[str]) -> None:
    """Refuse, before Hydra composes anything, a launch whose processes would write to different dirs."""
    given = any(a.startswith(("hydra.run.dir=", "hydra.sweep.dir=")) for a in argv)
    if _torchrun_ranks() and os.environ["TORCHELASTIC_RUN_ID"] in ("", "none") and not given:
        raise ConfigError(_NO_RUN_ID)
    if _user_started_node() is not None and not given:
        raise ConfigError(
            "NODE_RANK is set (nodes started by hand for Lightning's launcher): give hydra.run.dir=DIR, "
            "the same on every node, so they write one run"
        )


def launched_rank() -> int | None:
    """This process's global rank when torchrun or srun started it (they start every rank the same way,
    so each composes its own config); None under Lightning's own launcher or no launcher at all."""
    if "RANK" in os.environ and "TORCHELASTIC_RUN_ID" in os.environ:
        return int(os.environ["RANK"])
    if in_slurm_job() and "SLURM_PROCID" in os.environ:
        return int(os.environ["SLURM_PROCID"])
    return None


def is_rank_zero() -> bool:
    """Whether this process is (or will be) global rank 0, before the process group exists."""
    rank = launched_rank()
    if rank is not None:
        return rank == 0
    return os.environ.get("NODE_RANK", "0") == "0" and os.environ.get("LOCAL_RANK", "0") == "0"


def log_suffix() -> str:
    """`_rank<N>` (`_node<N>`) in the log file name of a rank (a node) other than 0 that its launcher (the
    user) started, so processes never share a file; Lightning names its children train_ddp_process_<N>."""
    rank, node = launched_rank(), _user_started_node()
    return f"_rank{rank}" if rank else f"_node{node}" if node else ""


def hydra_subdir() -> str | None:
    """Where Hydra saves the composed config (`.hydra/`): written by rank 0 only."""
    return None if launched_rank() or _user_started_node() else ".hydra"


def gpus_per_node(accelerator: str, devices: int | str) -> int:
    """GPUs a cluster job asks for per node: the trainer's devices when it trains on GPUs, else none."""
    return int(devices) if str(accelerator) in ("gpu", "cuda", "auto") and str(devices).isdigit() else 0


def ddp(timeout_min: float = 10.0, **kwargs: Any) -> Any:
    """Lightning's DDPStrategy with a collective timeout: a rank that waits for a peer that skipped a
    collective (or died) fails after `timeout_min` minutes with an error instead of hanging forever."""
    from lightning.pytorch.strategies import DDPStrategy

    if timeout_min <= 0:
        raise ConfigError(f"trainer.strategy.timeout_min must be > 0, got {timeout_min}")
    return DDPStrategy(timeout=timedelta(minutes=timeout_min), **kwargs)


def shard(count: int, rank: int, world_size: int) -> range:
    """Rank `rank`'s contiguous share of `count` items for evaluation: the shares are disjoint, their
    union is all items, none is repeated (sizes differ by at most one), so summed metrics are exact."""
    return range(rank * count // world_size, (rank + 1) * count // world_size)


def resume_point(out: Path, ckpt_path: str | None) -> str | None:
    """The checkpoint to resume from: the one asked for; in a requeued SLURM job (preempted, timed out, or
    requeued by Lightning on SIGUSR1 or by submitit) the newest one its run dir holds; else none. A rerun
    in a used dir must say what it wants (Lightning would silently resume from its files)."""
    if ckpt_path is not None:
        return ckpt_path
    saved = [*out.glob("hpc_ckpt_*.ckpt"), *(out / "checkpoints").glob("*.ckpt")]
    if not saved:
        return None
    requeued = int(os.environ.get("SLURM_RESTART_COUNT", "0")) > 0 or any(
        p.name.startswith("hpc_") for p in saved
    )
    if in_slurm_job() and requeued:
        newest = max(saved, key=lambda p: p.stat().st_mtime)
        logging.getLogger("cvnets").info("requeued SLURM job: resuming from %s", newest)
        return str(newest)
    # Every rank sees the same dir and refuses (none trains before all have joined), so none waits alone.
    raise ConfigError(
        f"run dir {out} already has checkpoints ({', '.join(sorted(p.name for p in saved))}): resume with "
        f"ckpt_path={max(saved, key=lambda p: p.stat().st_mtime)} or train into a new hydra.run.dir"
    )


_LAUNCHER_ENV = ("LOCAL_RANK", "NODE_RANK", "WORLD_SIZE", "MASTER_ADDR", "MASTER_PORT", "PL_GLOBAL_SEED")
_SWEEP_ENV = {k: os.environ[k] for k in _LAUNCHER_ENV if k in os.environ}  # as the sweep process started


def prepare_sweep_job(out: Path) -> None:
    """Inside a `-m` sweep, make Lightning's DDP launcher start this job's ranks, not the sweep again.

    Lightning builds its children's command from `sys.argv` and `hydra.run.dir`; in a multirun those are
    the sweep's command line (every child would run the whole sweep) and the single-run dir template.
    """
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode
    from omegaconf import read_write

    if not HydraConfig.initialized() or HydraConfig.get().mode != RunMode.MULTIRUN:
        return
    for key in _LAUNCHER_ENV:  # what the previous job's launcher left: this job must start its own ranks
        if key in _SWEEP_ENV:
            os.environ[key] = _SWEEP_ENV[key]
        else:
            os.environ.pop(key, None)
    import torch

    if torch.distributed.is_available() and torch.distributed.is_initialized():
        torch.distributed.destroy_process_group()
    hydra_cfg = HydraConfig.get()
    sys.argv = [sys.argv[0], *hydra_cfg.overrides.task]
    with read_write(hydra_cfg.run):
        hydra_cfg.run.dir = str(out)
