"""Lightning pieces the framework adds: atomic checkpoint writes and exact mid-epoch resume."""

import os
from pathlib import Path
from typing import Any

import lightning as L
import torch
from lightning.pytorch.callbacks import ModelCheckpoint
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
    """Reseed torch before each training step from (seed, global step).

    Dropout and augmentation then draw the same numbers at a given step however the run got there
    (fresh, resumed at an epoch boundary or mid-epoch), and whatever validation or data loading consumed.
    """

    def __init__(self, seed: int) -> None:
        self.seed = seed

    def on_train_batch_start(
        self, trainer: L.Trainer, pl_module: L.LightningModule, batch: Any, idx: int
    ) -> None:
        torch.manual_seed(self.seed * 1_000_003 + trainer.global_step)
