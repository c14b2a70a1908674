"""Lightning pieces the framework adds: atomic checkpoint writes, exact mid-epoch resume, and signals
(SIGTERM, SLURM's requeue signal) handled by every rank at the same step."""

import os
import signal
from pathlib import Path
from typing import Any

import lightning as L
import torch
from lightning.pytorch.callbacks import ModelCheckpoint, OnExceptionCheckpoint
from lightning.pytorch.plugins.io import TorchCheckpointIO


class AtomicCheckpointIO(TorchCheckpointIO):
    """Writes to a temporary file, fsyncs, then renames over the target: a crash never leaves half a file."""

    def save_checkpoint(self, checkpoint: dict[str, Any], path: Any, storage_options: Any = None) -> None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
        try:
            with open(tmp, "wb") as f:
                torch.save(checkpoint, f)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)


class InterruptedCheckpoint(OnExceptionCheckpoint):
    """Saves `interrupted.ckpt` when training stops on a signal or a crash, but not on a cvnets error (a
    refused setting or a NaN loss): those leave nothing worth resuming, and a checkpoint saved before the
    training state was restored would resume from the wrong place."""

    def on_exception(
        self, trainer: L.Trainer, pl_module: L.LightningModule, exception: BaseException
    ) -> None:
        from cvnets.cli import user_error

        if user_error(exception) is None:
            super().on_exception(trainer, pl_module, exception)


class RunCheckpoint(ModelCheckpoint):
    """ModelCheckpoint that keeps its best-so-far score when a run resumes into a new run dir.

    Lightning's own drops the score when the directory changed, so the first validation after a resume
    would replace a better model. Files outside the current directory are never deleted by Lightning.
    """

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        super().load_state_dict({**state_dict, "dirpath": self.dirpath})


class ResumeDataPosition(L.Callback):
    """After a mid-epoch resume, skip the samples of the epoch that the run had already trained on.

    The count is read when the sampler is first iterated: Lightning settles its batch progress after
    `on_train_start`, but before it creates the epoch's data iterator.
    """

    def on_train_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        loader = trainer.train_dataloader
        sampler = getattr(loader, "sampler", None)
        if hasattr(sampler, "skip_once"):
            progress = trainer.fit_loop.epoch_loop.batch_progress.current
            sampler.skip_once(lambda: progress.completed * loader.batch_size)


class SeedEveryStep(L.Callback):
    """Reseed torch before each training step from (seed, global step, rank).

    Dropout and augmentation then draw the same numbers at a given step however the run got there
    (fresh, resumed at an epoch boundary or mid-epoch), and whatever validation or data loading consumed.
    """

    def __init__(self, seed: int) -> None:
        self.seed = seed

    def on_train_batch_start(
        self, trainer: L.Trainer, pl_module: L.LightningModule, batch: Any, idx: int
    ) -> None:
        # Each rank draws its own numbers (rank 0 those of a single-process run).
        torch.manual_seed(self.seed * 1_000_003 + trainer.global_step + 7_919 * trainer.global_rank)


class SignalsBetweenSteps(L.Callback):
    """Handles SIGTERM and SIGUSR1 after a training step, on every rank at the same step.

    Lightning's handlers run where the signal interrupts a rank and issue collectives there (a broadcast
    on SIGTERM, the checkpoint's barrier on SLURM's SIGUSR1): with several ranks they meet another rank's
    gradient all-reduce and crash or hang. This callback replaces them, once training starts, by handlers
    that only record the signal; after each training batch the ranks combine what they received (one
    small all-reduce) and all call Lightning's handlers for it together, so stopping (interrupted.ckpt)
    and SLURM's save-and-requeue (hpc_ckpt_N.ckpt) happen in step on every rank. A signal is acted on at
    the end of the current training batch (or after a validation that is running).
    """

    SIGNALS = tuple(s for s in (getattr(signal, "SIGTERM", None), getattr(signal, "SIGUSR1", None)) if s)

    def __init__(self) -> None:
        self._handlers: dict[int, Any] = {}
        self._pending: set[int] = set()

    def on_train_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._pending.clear()
        for sig in self.SIGNALS:
            current = signal.getsignal(sig)
            if callable(current):  # Lightning's handler (or a user's); defaults are left alone
                self._handlers[sig] = current
                signal.signal(sig, self._record)

    def _record(self, signum: int, frame: Any) -> None:
        self._pending.add(signum)

    def on_train_batch_end(self, trainer: L.Trainer, *args: Any) -> None:
        if not self._handlers:
            return
        received = set(self._pending)
        if trainer.world_size > 1 and torch.distributed.is_initialized():  # what any rank received
            flags = torch.tensor([s in received for s in self.SIGNALS], device=trainer.strategy.root_device)
            torch.distributed.all_reduce(flags, op=torch.distributed.ReduceOp.MAX)
            received = {s for s, flag in zip(self.SIGNALS, flags.tolist(), strict=True) if flag}
        for sig in received & self._handlers.keys():
            self._pending.discard(sig)
            self._handlers[sig](sig, None)

    def on_train_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        for sig, handler in self._handlers.items():  # restore Lightning's until it restores its own
            signal.signal(sig, handler)
        self._handlers.clear()
