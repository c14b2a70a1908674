"""What every task shares: building its network from plain-data config, optimization, safety checks,
the export contract and loading from a checkpoint without the Trainer."""

import inspect
import json
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Self

import lightning as L
import numpy as np
import torch
import torch.nn.functional as F
from hydra.utils import get_class, instantiate
from torch import nn
from torchmetrics import MeanMetric

from cvnets import __version__
from cvnets.errors import ConfigError, CvnetsError
from cvnets.models import Normalize, check_input_size

# Evaluation values are logged after a torchmetrics compute(), which already gathered every rank's state,
# so they are the same on all ranks: Lightning's advice to all-reduce them (sync_dist) does not apply.
warnings.filterwarnings("ignore", message=r"It is recommended to use `self\.log\('(val|test)/")


class NonFiniteLossError(CvnetsError):
    """Training produced a NaN or infinite loss."""


ExampleInput = torch.Tensor | tuple[torch.Tensor, ...]
"""One check input of an export: a Tensor for a single-input graph, else a tuple in `input_names` order."""


@dataclass
class ExportSpec:
    """How a task's network becomes an ONNX graph and how to tell the export is faithful.

    A graph has one input per name in `input_names`, each float32 NCHW in [0, 1]; `module` takes them
    positionally in that order. Every example feeds them all, and their batch is the first tensor's.
    """

    module: nn.Module  # inputs in [0, 1] -> tuple of outputs
    output_names: list[str]
    dynamic_axes: dict[str, dict[int, str]]  # keyed by input and output names
    metadata: dict[str, str]
    check: Callable[[list[np.ndarray], list[np.ndarray]], None]  # (torch outputs, ort outputs); raises
    examples: list[ExampleInput] = field(default_factory=list)  # inputs to check with, batch 1 and > 1
    input_names: list[str] = field(default_factory=lambda: ["image"])
    # True: every float output must match PyTorch element by element within the export's tolerance.
    # False: outputs are sets whose order may differ (e.g. detections); `check` alone compares them.
    elementwise: bool = True
    # What PyTorch runs in the self-check, when `module` is an export-time rewrite of the trained network
    # (the same function, computed differently): the graph is then checked against what was trained.
    reference: nn.Module | None = None


class VisionTask(L.LightningModule):
    """A network `Normalize -> model` built from plain data, so hparams load with `weights_only=True`.

    Subclasses define `step(batch, stage)` returning the loss, their metrics (`log_epoch` logs those
    computed once per evaluation epoch), `export_spec` and `save_pictures`. Metrics are logged as
    `<stage>/<name>`; the task's config names the headline one, which selects checkpoints.
    """

    task_name: str = ""

    def __init__(
        self,
        model: dict,
        optimizer: dict,
        class_names: list[str],
        in_channels: int,
        image_size: list[int],
        mean: list[float],
        std: list[float],
        scheduler: dict | None = None,
        channels_last: bool = False,
    ) -> None:
        super().__init__()
        self.save_hyperparameters()
        lr = optimizer.get("lr")
        if lr is None or not isinstance(lr, int | float) or lr < 0:
            raise ConfigError(f"module.optimizer.lr must be a number >= 0, got {lr!r}")
        if len(mean) != in_channels:
            raise ConfigError(f"data.mean has {len(mean)} values but the images have {in_channels} channels")
        self.class_names = list(class_names)
        self.net = self.build_network(model, in_channels, mean, std)
        self.eval_losses = nn.ModuleDict()  # MeanMetrics made on first use (log_loss)

    def instantiate_model(self, model: dict, check_size: bool = True, **kwargs: Any) -> nn.Module:
        """The configured model with `kwargs` (channels, outputs), checked against the training size
        unless the task pads its inputs itself (`check_size=False`)."""
        try:
            net = instantiate(model, **kwargs)
        except Exception as e:  # Hydra wraps the model's own error; show the model config that failed
            raise ConfigError(f"cannot build model {model.get('_target_')!r}: {e}") from e
        if check_size:
            check_input_size(net, tuple(self.hparams.image_size))
        return net

    def build_network(self, model: dict, in_channels: int, mean: list[float], std: list[float]) -> nn.Module:
        """`Normalize -> model` on one image; tasks whose graphs take several images build their own."""
        net = self.instantiate_model(model, in_channels=in_channels, num_classes=len(self.class_names))
        return nn.Sequential(Normalize(mean, std), net)

    def use_method(self, name: str, **params: Any) -> None:
        """Replace the network by a classical method (`eval.py method=NAME`), for tasks that have some."""
        raise ConfigError(
            f"task {self.task_name!r} has no classical methods; give ckpt_path instead of method"
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)

    def step(self, batch: Any, stage: str) -> torch.Tensor:
        raise NotImplementedError

    channels_last_inputs = True  # False: the network lays out its own input (with channels_last on)

    def _memory_format(self) -> torch.memory_format:
        return torch.channels_last if self.hparams.channels_last else torch.contiguous_format

    def on_fit_start(self) -> None:
        # channels_last (NHWC) lets oneDNN run convolutions much faster on CPUs; exports stay NCHW.
        self.to(memory_format=self._memory_format())

    on_test_start = on_validation_start = on_fit_start

    def transfer_batch_to_device(self, batch: Any, device: torch.device, dataloader_idx: int) -> Any:
        batch = super().transfer_batch_to_device(batch, device, dataloader_idx)
        if (
            self.hparams.channels_last
            and self.channels_last_inputs
            and isinstance(batch, list | tuple)
            and batch
        ):
            batch = [_channels_last(batch[0]), *batch[1:]]
        return batch

    def training_step(self, batch: Any, batch_idx: int) -> torch.Tensor:
        loss = self.step(batch, "train")
        if not torch.isfinite(loss):
            raise NonFiniteLossError(
                f"the training loss became {loss.item()} at epoch {self.current_epoch}, "
                f"step {self.global_step}; lower module.optimizer.lr or set trainer.gradient_clip_val=1.0"
            )
        return loss

    def log_loss(self, stage: str, value: torch.Tensor, batch_size: int, name: str = "loss") -> None:
        """Log a loss as `<stage>/<name>`: per step and per epoch in training; in evaluation the mean over
        all samples of all ranks (a MeanMetric weighted by batch size), exact under DDP however the split
        divides between ranks. Not Lightning's `sync_dist`: it averages the ranks' sample counts in their
        integer dtype, so with 50 + 51 samples it divides by 50, not 50.5 (measured: 2.218 for 2.196)."""
        if stage == "train":
            self.log(
                f"train/{name}",
                value,
                on_step=True,
                on_epoch=True,
                prog_bar=name == "loss",
                batch_size=batch_size,
            )
            return
        key = f"{stage}_{name}"
        if key not in self.eval_losses:
            self.eval_losses[key] = MeanMetric().to(self.device)
        metric = self.eval_losses[key]
        metric.update(value.detach().float(), batch_size)
        self.log(
            f"{stage}/{name}",
            metric,
            on_step=False,
            on_epoch=True,
            batch_size=batch_size,
            metric_attribute=f"eval_losses.{key}",
        )

    def validation_step(self, batch: Any, batch_idx: int) -> None:
        self.step(batch, "val")

    def test_step(self, batch: Any, batch_idx: int) -> None:
        # The test split scores the weights as the checkpoint and the export hold them, in fp32, under any
        # training precision: metrics.json then equals what eval.py (precision 32-true) reads from the
        # checkpoint and, to float rounding, from the ONNX file. Validation, which only ranks checkpoints,
        # keeps the training precision's speed.
        with torch.autocast(self.device.type, enabled=False):
            self.step(batch, "test")

    def log_epoch(self, stage: str) -> None:
        """Log what the task computes once per evaluation epoch (`stage` "val" or "test"): metrics that
        are not per-step means, computed here, where they sync across processes."""

    def on_validation_epoch_end(self) -> None:
        self.log_epoch("val")

    def on_test_epoch_end(self) -> None:
        self.log_epoch("test")

    def configure_optimizers(self) -> Any:
        opt_cfg = dict(self.hparams.optimizer, _partial_=True)
        optimizer = instantiate(opt_cfg)(self.parameters())
        if not self.hparams.scheduler:
            return optimizer
        sched_cfg = dict(self.hparams.scheduler)
        interval = sched_cfg.pop("interval", "epoch")
        make = instantiate(dict(sched_cfg, _partial_=True))
        extra = {}
        if "total_steps" in inspect.signature(get_class(sched_cfg["_target_"])).parameters:
            extra["total_steps"] = self.trainer.estimated_stepping_batches  # run length, for one-cycle
            self._check_schedule_length(extra["total_steps"])
        scheduler = make(optimizer, **extra)
        return {"optimizer": optimizer, "lr_scheduler": {"scheduler": scheduler, "interval": interval}}

    def _check_schedule_length(self, total_steps: int) -> None:
        """A run resumed with other trainer settings (a larger max_epochs, other limits or data) would
        outgrow its fixed-length schedule mid-run; refuse before training, saying what to do instead."""
        path = self.trainer.ckpt_path
        if not path:
            return
        ckpt = torch.load(path, map_location="cpu", weights_only=True, mmap=True)  # reads one number
        planned = next(iter(ckpt.get("lr_schedulers") or []), {}).get("total_steps")
        if planned is not None and planned != total_steps:
            raise ConfigError(
                f"{path} was trained on a one-cycle schedule of {planned} steps, these settings need "
                f"{total_steps} steps: a fixed-length schedule cannot be extended. Resume with the run's "
                f"own trainer settings, or start a new run from its weights (new schedule): init_from={path}"
            )

    def base_metadata(self) -> dict[str, str]:
        """ONNX metadata every task writes; tasks add their own keys."""
        return {
            "cvnets.task": self.task_name,
            "cvnets.class_names": json.dumps(self.class_names),
            "cvnets.input_size": json.dumps(list(self.hparams.image_size)),
            "cvnets.input_channels": str(self.hparams.in_channels),
            "cvnets.version": __version__,
        }

    def export_examples(self, inputs: ExampleInput) -> list[ExampleInput]:
        """Inputs for the export self-check, from a few test samples: batch 1 and batch > 1.

        `inputs` is a batch of the graph's input (a Tensor) or of each of its inputs (a tuple of Tensors).
        """
        if isinstance(inputs, torch.Tensor):
            return [inputs[:1], inputs]
        return [tuple(x[:1] for x in inputs), tuple(inputs)]

    def export_spec(self, examples: list[ExampleInput]) -> ExportSpec:
        raise NotImplementedError

    def save_pictures(self, output_dir: Path, datamodule: L.LightningDataModule) -> list[Path]:
        """Write PNGs worth looking at after training; returns their paths."""
        return []

    def save_tables(self, output_dir: Path) -> list[Path]:
        """Write the last test epoch's per-item results (CSV, e.g. one row per video) into the run dir;
        returns their paths. Called on the global-zero process after testing (train.py, eval.py)."""
        return []

    @classmethod
    def from_checkpoint(cls, path: str | Path) -> Self:
        """Rebuild a task from a checkpoint outside the Trainer (plain data only: weights_only=True)."""
        path = Path(path)
        if not path.is_file():
            raise ConfigError(f"ckpt_path {str(path)!r} does not exist")
        try:
            ckpt = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as e:
            raise ConfigError(f"ckpt_path {str(path)!r} is not a readable cvnets checkpoint ({e})") from e
        if "hyper_parameters" not in ckpt or "state_dict" not in ckpt:
            raise ConfigError(f"ckpt_path {str(path)!r} is not a Lightning checkpoint (no hyper_parameters)")
        task = cls(**ckpt["hyper_parameters"])
        task.load_state_dict(ckpt["state_dict"])
        return task.eval()


def checkpoint_of(path: str | Path) -> Path:
    """A .ckpt file, or a run dir's best checkpoint (its last one if it has no best)."""
    path = Path(path)
    if path.is_dir():
        for name in ("best.ckpt", "last.ckpt"):
            if (path / "checkpoints" / name).is_file():
                return path / "checkpoints" / name
        raise ConfigError(f"init_from {str(path)!r}: a run dir with checkpoints/best.ckpt or last.ckpt")
    if path.suffix != ".ckpt" or not path.is_file():
        raise ConfigError(f"init_from {str(path)!r}: must be an existing .ckpt file or a run dir")
    return path


def init_weights(task: VisionTask, path: str | Path) -> list[str]:
    """Start `task` from another run's weights (fine-tuning); returns warnings about what did not carry.

    Tensors are matched by name and shape. A tensor that differs only in its first dimension, where the
    source had one row per class and the task has one per class too (a classifier or a head's class
    channels), is copied row by row for the classes both know, by name; new classes keep their fresh
    initialisation. Everything else that does not fit keeps its fresh initialisation too.
    """
    path = checkpoint_of(path)
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
        source, old_names = ckpt["state_dict"], list(ckpt["hyper_parameters"]["class_names"])
    except Exception as e:
        raise ConfigError(f"init_from {str(path)!r} is not a readable cvnets checkpoint ({e})") from e
    new_names = task.class_names
    rows = [(i, old_names.index(n)) for i, n in enumerate(new_names) if n in old_names]
    target = task.state_dict()
    loaded, remapped, skipped = 0, [], []
    for key, value in target.items():
        src = source.get(key)
        if src is None:
            skipped.append(key)
        elif src.shape == value.shape:
            target[key] = src
            loaded += 1
        elif (
            src.ndim == value.ndim
            and src.shape[1:] == value.shape[1:]
            and (src.shape[0], value.shape[0]) == (len(old_names), len(new_names))
        ):
            fresh = value.clone()
            for new, old in rows:
                fresh[new] = src[old]
            target[key] = fresh
            remapped.append(key)
        else:
            skipped.append(key)
    if not loaded:
        raise ConfigError(f"init_from {str(path)!r}: no weights fit this model (another model or task?)")
    task.load_state_dict(target)
    notes = []
    if remapped:
        new = [n for n in new_names if n not in old_names]
        dropped = [n for n in old_names if n not in new_names]
        notes.append(
            f"init_from: class rows of {', '.join(remapped)} rebuilt by name; new classes (fresh "
            f"weights): {', '.join(new) or 'none'}; source classes not in this data: "
            f"{', '.join(dropped) or 'none'}"
        )
    if skipped:
        notes.append(f"init_from: {len(skipped)} tensors did not fit and start fresh: {', '.join(skipped)}")
    return notes


def resized_examples(inputs: tuple[torch.Tensor, ...], multiple: int) -> list[tuple[torch.Tensor, ...]]:
    """Export-check inputs of a graph with dynamic height and width: batch 1 at the inputs' size, and
    batch 3 resized to a second size (also multiples of `multiple`), so both axes are really dynamic."""
    h, w = inputs[0].shape[-2:]
    h2, w2 = (
        max(multiple, (h + h // 2) // multiple * multiple),
        max(multiple, (w - multiple) // multiple * multiple),
    )
    other = tuple(F.interpolate(x[:3], size=(h2, w2), mode="bilinear", align_corners=False) for x in inputs)
    return [tuple(x[:1] for x in inputs), other]


def _channels_last(inputs: Any) -> Any:
    """A batch's input(s) in NHWC memory: the Tensor, or each 4-D Tensor of a tuple/list of inputs."""
    if isinstance(inputs, torch.Tensor):
        return inputs.contiguous(memory_format=torch.channels_last)
    if isinstance(inputs, list | tuple):
        converted = [
            x.contiguous(memory_format=torch.channels_last)
            if isinstance(x, torch.Tensor) and x.ndim == 4
            else x
            for x in inputs
        ]
        return tuple(converted) if isinstance(inputs, tuple) else converted
    return inputs
