"""Semantic segmentation: cross-entropy (+ Dice), dataset-pooled IoU, logits + class map on export."""

import json
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from torchmetrics.classification import MulticlassJaccardIndex

from cvnets.data.segmentation import IGNORE_INDEX
from cvnets.errors import CvnetsError
from cvnets.tasks.base import ExportSpec, VisionTask
from cvnets.visualize import palette_for, save_png, segmentation_panel

STAGES = ("val", "test")  # per-pixel metrics on every training batch would cost more than the step
MIN_AGREEMENT = 0.9999  # fraction of pixels whose class ONNX Runtime and PyTorch must agree on


class _WithClassMap(nn.Module):
    """Exported graph: image in [0, 1] -> (logits, class map)."""

    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        logits = self.net(image)
        return logits, logits.argmax(dim=1)


def dice_loss(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """1 - mean soft Dice over the classes present in the batch; ignored pixels do not count."""
    valid = target != IGNORE_INDEX
    probs = logits.softmax(1) * valid[:, None]
    onehot = F.one_hot(target.clamp_max(logits.shape[1] - 1) * valid, logits.shape[1]).permute(0, 3, 1, 2)
    onehot = onehot * valid[:, None]
    inter = (probs * onehot).sum((0, 2, 3))
    total = probs.sum((0, 2, 3)) + onehot.sum((0, 2, 3))
    present = onehot.sum((0, 2, 3)) > 0
    return 1 - (2 * inter[present] / total[present].clamp_min(1e-6)).mean()


class SegmentationTask(VisionTask):
    """Headline `miou`: IoU per class from a confusion matrix pooled over the whole split, then averaged.

    (torchmetrics' MulticlassJaccardIndex accumulates the matrix; `segmentation.MeanIoU` would average
    per image, a different number.) Also logs `pixel_accuracy` and `iou_<class>` on test.
    """

    task_name = "segmentation"

    def __init__(self, *args: Any, dice_weight: float = 0.0, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        if dice_weight < 0:
            raise CvnetsError(f"module.dice_weight must be >= 0, got {dice_weight}")
        n = len(self.class_names)
        # One confusion matrix per stage, pooled over the split: per-class IoU and pixel accuracy read it.
        self.iou = nn.ModuleDict(
            {f"{s}_": MulticlassJaccardIndex(n, average="none", ignore_index=IGNORE_INDEX) for s in STAGES}
        )

    def step(self, batch: Any, stage: str) -> torch.Tensor:
        x, y = batch
        logits = self(x)
        loss = F.cross_entropy(logits, y, ignore_index=IGNORE_INDEX)
        if self.hparams.dice_weight:
            loss = loss + self.hparams.dice_weight * dice_loss(logits, y)
        self.log_loss(stage, loss, len(x))
        if stage in STAGES:
            self.iou[f"{stage}_"].update(logits.argmax(1), y)
        return loss

    def log_epoch(self, stage: str) -> None:
        metric = self.iou[f"{stage}_"]
        iou = metric.compute()  # synced across processes; `confmat` below is then the pooled matrix
        confmat = metric.confmat
        self.log(f"{stage}/miou", iou.mean(), prog_bar=True)
        self.log(f"{stage}/pixel_accuracy", confmat.diag().sum() / confmat.sum().clamp_min(1))
        if stage == "test":
            for name, value in zip(self.class_names, iou, strict=True):
                self.log(f"test/iou_{name}", value)
        metric.reset()

    def export_examples(self, images: torch.Tensor) -> list[torch.Tensor]:
        """Batch 1 at the training size and batch 3 at another size, both multiples of what the net needs."""
        m = getattr(self.net[1], "size_multiple", 1)
        h, w = images.shape[-2:]
        h2, w2 = max(m, (h - m) // m * m), max(m, (w + w // 2) // m * m)
        other = F.interpolate(images[:3], size=(h2, w2), mode="bilinear", align_corners=False)
        return [images[:1], other]

    def export_spec(self, examples: list[torch.Tensor]) -> ExportSpec:
        def check(torch_out: list[np.ndarray], ort_out: list[np.ndarray]) -> None:
            agree = float((torch_out[1] == ort_out[1]).mean())
            if agree < MIN_AGREEMENT:
                raise CvnetsError(f"ONNX export check failed: class maps agree on {agree:.4%} of pixels")

        dims = {0: "batch", 2: "height", 3: "width"}
        return ExportSpec(
            module=_WithClassMap(self.net),
            output_names=["logits", "class_map"],
            dynamic_axes={"image": dims, "logits": dims, "class_map": {0: "batch", 1: "height", 2: "width"}},
            metadata={
                **self.base_metadata(),
                "cvnets.size_multiple": str(getattr(self.net[1], "size_multiple", 1)),
                "cvnets.palette": json.dumps(palette_for(len(self.class_names))),
            },
            check=check,
            examples=examples,
        )

    @torch.no_grad()
    def save_pictures(self, output_dir: Path, datamodule: L.LightningDataModule) -> list[Path]:
        test = datamodule.dataset("test")
        items = [test[i] for i in range(min(6, len(test)))]
        x = torch.stack([im for im, _ in items])
        pred = self.eval()(x.to(self.device)).argmax(1).cpu()
        panel = segmentation_panel(x, torch.stack([m for _, m in items]), pred, self.class_names)
        return [save_png(panel, output_dir / "test_predictions.png")]
