"""Image classification: cross-entropy, accuracy, confusion matrix, logits + probabilities on export."""

import json
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from torchmetrics.classification import MulticlassAccuracy, MulticlassConfusionMatrix

from cvnets.errors import ConfigError, CvnetsError
from cvnets.runtime.framing import FRAMINGS
from cvnets.tasks.base import ExportSpec, VisionTask
from cvnets.visualize import confusion_matrix_image, labelled_grid, save_png

STAGES = ("train", "val", "test")


class _WithProbabilities(nn.Module):
    """Exported graph: image in [0, 1] -> (logits, probabilities)."""

    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        logits = self.net(image)
        return logits, logits.softmax(dim=1)


class ClassificationTask(VisionTask):
    """Cross-entropy (optional label smoothing); headline metric `accuracy` (fraction in [0, 1]).

    `framing` is how the runtime turns a user's image into the model's input, written to the ONNX
    metadata: `resize` (any photo, resized) or `digit` (MNIST framing: ink made light on dark, uneven
    light flattened, the digit found, boxed and centred by mass; cvnets.runtime.framing).
    """

    task_name = "classification"

    def __init__(
        self, *args: Any, label_smoothing: float = 0.0, framing: str = "resize", **kwargs: Any
    ) -> None:
        if framing not in FRAMINGS:
            raise ConfigError(f"module.framing must be one of {', '.join(FRAMINGS)}; got {framing!r}")
        if framing == "digit" and kwargs.get("in_channels", 1) != 1:
            raise ConfigError("module.framing=digit needs single-channel input (data.channels=1)")
        super().__init__(*args, **kwargs)
        n = len(self.class_names)
        # ModuleDict keys must not shadow nn.Module attributes such as `train`.
        self.accuracy = nn.ModuleDict({f"{s}_": MulticlassAccuracy(n, average="micro") for s in STAGES})
        self.confusion = MulticlassConfusionMatrix(n)

    def step(self, batch: Any, stage: str) -> torch.Tensor:
        x, y = batch
        logits = self(x)
        loss = F.cross_entropy(logits, y, label_smoothing=self.hparams.label_smoothing)
        acc = self.accuracy[f"{stage}_"]
        acc(logits, y)
        self.log_loss(stage, loss, len(x))
        self.log(f"{stage}/accuracy", acc, on_step=False, on_epoch=True, prog_bar=True)
        if stage == "test":
            self.confusion.update(logits, y)
        return loss

    def on_test_epoch_start(self) -> None:
        self.confusion.reset()

    def on_test_epoch_end(self) -> None:
        # Computed here, on every rank at once (it syncs across processes), for save_pictures.
        self.test_confusion = self.confusion.compute().cpu().numpy()
        for name, row in zip(self.class_names, self.test_confusion, strict=True):
            if row.sum():  # accuracy (recall) per class, of the classes the test data has
                self.log(f"test/accuracy_{name}", float(row[self.class_names.index(name)] / row.sum()))

    def export_spec(self, examples: list[torch.Tensor]) -> ExportSpec:
        def check(torch_out: list[np.ndarray], ort_out: list[np.ndarray]) -> None:
            if not np.array_equal(torch_out[0].argmax(1), ort_out[0].argmax(1)):
                raise CvnetsError("ONNX export check failed: predicted classes differ from PyTorch")

        return ExportSpec(
            module=_WithProbabilities(self.net),
            output_names=["logits", "probabilities"],
            dynamic_axes={"image": {0: "batch"}, "logits": {0: "batch"}, "probabilities": {0: "batch"}},
            metadata={**self.base_metadata(), "cvnets.framing": self.hparams.framing},
            check=check,
            examples=examples,
        )

    @torch.no_grad()
    def save_pictures(self, output_dir: Path, datamodule: L.LightningDataModule) -> list[Path]:
        train = datamodule.dataset("train") if datamodule.configs.get("train") else None
        test = datamodule.dataset("test")
        paths = []
        if train is not None:
            items = [train[i] for i in range(min(64, len(train)))]
            labels = [self.class_names[y] for _, y in items]
            grid = labelled_grid(torch.stack([x for x, _ in items]), labels)
            paths.append(save_png(grid, output_dir / "train_samples.png"))
        items = [test[i] for i in range(min(64, len(test)))]
        x = torch.stack([im for im, _ in items])
        pred = self.eval()(x.to(self.device)).argmax(1).cpu().tolist()
        labels = [
            f"{self.class_names[p]}/{self.class_names[y]}" for p, (_, y) in zip(pred, items, strict=True)
        ]
        ok = [p == y for p, (_, y) in zip(pred, items, strict=True)]
        paths.append(save_png(labelled_grid(x, labels, ok), output_dir / "test_predictions.png"))
        cm = getattr(self, "test_confusion", None)
        if cm is not None:
            paths.append(
                save_png(confusion_matrix_image(cm, self.class_names), output_dir / "confusion_matrix.png")
            )
            (output_dir / "confusion_matrix.json").write_text(
                json.dumps({"class_names": self.class_names, "matrix": cm.tolist()})
            )
        return paths
