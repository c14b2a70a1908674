"""Object detection: a model's own loss, COCO mAP through torchmetrics, NMS inside the exported graph.

A detection model (cvnets.models.yolo.YOLO, cvnets.models.yolov1.YOLOv1) is an nn.Module whose raw
output `loss(out, targets)` trains and `decode(out)` turns into candidate boxes (N, A, 4: x1 y1 x2 y2 in
input pixels) and class scores (N, A, C). `select` is the one NMS every path uses (validation, test,
export, and so the runtime): per class, candidates above a score threshold, torchvision's NMS, then the
best `max_detections` of each image, padded into (N, max_det, 6: x1 y1 x2 y2 score class) and counted.
Exported, the NMS is ONNX's NonMaxSuppression, so the graph's outputs are final detections.
"""

import json
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
import torch
from torch import nn
from torchmetrics.detection import MeanAveragePrecision
from torchvision.ops import batched_nms, box_iou

from cvnets.errors import ConfigError, CvnetsError
from cvnets.runtime.images import LETTERBOX_FILL
from cvnets.tasks.base import ExportSpec, VisionTask
from cvnets.visualize import detection_panel, precision_recall_image, save_png

STAGES = ("val", "test")
MIN_BOX_IOU, MAX_SCORE_DIFF = 0.99, 1e-4  # what the export check demands of ONNX Runtime's detections
COCO_KEYS = ("map", "map_50", "map_75", "map_small", "map_medium", "map_large", "mar_1", "mar_10", "mar_100")


class _NonMaxSuppression(torch.autograd.Function):
    """Per image and class: candidates scoring above `score_threshold`, NMS at `iou_threshold`.

    Returns (K, 3) int64 rows (image, class, candidate) as ONNX's NonMaxSuppression does, which is what
    the graph holds when exported (boxes (N, A, 4) corner format, scores (N, C, A)).
    """

    @staticmethod
    def forward(ctx, boxes, scores, max_per_class: int, iou_threshold: float, score_threshold: float):
        rows = []
        for b in range(boxes.shape[0]):
            cls, cand = (scores[b] > score_threshold).nonzero(as_tuple=True)
            keep = batched_nms(boxes[b, cand], scores[b, cls, cand], cls, iou_threshold)
            # Not capped at max_per_class per class as ONNX's op is: `select` keeps the best max_per_class
            # of the whole image, which never include a class's boxes beyond its first max_per_class.
            rows.append(torch.stack([torch.full_like(cls[keep], b), cls[keep], cand[keep]], 1))
        return torch.cat(rows) if rows else torch.zeros(0, 3, dtype=torch.long)

    @staticmethod
    def symbolic(g, boxes, scores, max_per_class, iou_threshold, score_threshold):
        def const(value, dtype):
            return g.op("Constant", value_t=torch.tensor([value], dtype=dtype))

        return g.op(
            "NonMaxSuppression",
            boxes,
            scores,
            const(max_per_class, torch.int64),
            const(iou_threshold, torch.float32),
            const(score_threshold, torch.float32),
        )


def select(
    boxes: torch.Tensor,
    scores: torch.Tensor,
    score_threshold: float,
    iou_threshold: float,
    max_detections: int,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Final detections from candidates: (N, max_det, 6) x1 y1 x2 y2 score class, zero-padded, and the
    number of real rows per image (N,). Traceable, so the exported graph runs this very code."""
    n = boxes.shape[0]
    rows = _NonMaxSuppression.apply(
        boxes, scores.transpose(1, 2).contiguous(), max_detections, iou_threshold, score_threshold
    )
    b, c, a = rows[:, 0], rows[:, 1], rows[:, 2]
    score = scores[b, a, c]
    order = torch.argsort(b.to(score.dtype) * 2 + (1 - score))  # by image, then best first
    b, c, a, score = b[order], c[order], a[order], score[order]
    counts = (b[None, :] == torch.arange(n, device=b.device)[:, None]).sum(1)
    rank = torch.arange(b.shape[0], device=b.device) - (counts.cumsum(0) - counts)[b]
    keep = rank < max_detections
    found = torch.cat([boxes[b, a], score[:, None], c[:, None].to(score.dtype)], 1)
    # A scatter, not `out[rows] = found`: traced with exactly one detection, the exporter fixes that
    # assignment's value shape to (6,), and the graph then fails on any other count.
    slots = (b * max_detections + rank)[keep]
    out = torch.zeros(n * max_detections, 6, dtype=boxes.dtype, device=boxes.device)
    out = out.scatter(0, slots[:, None].expand(-1, 6), found[keep])
    return out.view(n, max_detections, 6), counts.clamp(max=max_detections)


class _EndToEnd(nn.Module):
    """Exported graph: image in [0, 1] -> (detections (N, max_det, 6), num_detections (N,))."""

    def __init__(self, net: nn.Module, decode: Any, nms: dict) -> None:
        super().__init__()
        self.net, self.decode, self.nms = net, decode, nms

    def forward(self, image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        boxes, scores = self.decode(self.net(image))
        return select(boxes, scores, **self.nms)


class _Raw(nn.Module):
    """Exported graph without NMS: image -> (boxes (N, A, 4) x1 y1 x2 y2, scores (N, A, C))."""

    def __init__(self, net: nn.Module, decode: Any) -> None:
        super().__init__()
        self.net, self.decode = net, decode

    def forward(self, image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.decode(self.net(image))


def _check_nms(nms: dict, key: str) -> dict:
    expected = {"score_threshold", "iou_threshold", "max_detections"}
    if set(nms) != expected:
        raise ConfigError(f"module.{key} must set exactly {sorted(expected)}, got {sorted(nms)}")
    if not (0 <= nms["score_threshold"] < 1 and 0 < nms["iou_threshold"] <= 1):
        raise ConfigError(f"module.{key}: score_threshold must be in [0, 1) and iou_threshold in (0, 1]")
    if not isinstance(nms["max_detections"], int) or nms["max_detections"] < 1:
        raise ConfigError(f"module.{key}.max_detections must be a positive integer")
    return {k: nms[k] for k in ("score_threshold", "iou_threshold", "max_detections")}


class DetectionTask(VisionTask):
    """Headline `map` (COCO mAP@[.5:.95]); metrics.json also holds map_50, map_75, map_small|medium|large,
    mar_1|10|100 and ap_<class>, from torchmetrics' MeanAveragePrecision on pycocotools, in the
    coordinates of the original images (letterboxing undone), so a COCO folder is scored as COCO scores it.

    `nms` sets the exported graph's (and so predict.py's) thresholds; `eval_nms` those of the metric,
    whose score threshold is near 0 as COCO evaluation expects (it ranks, it does not threshold).
    """

    task_name = "detection"

    def __init__(
        self,
        *args: Any,
        nms: dict | None = None,
        eval_nms: dict | None = None,
        export_nms: bool = True,
        **kwargs: Any,
    ) -> None:
        super().__init__(*args, **kwargs)
        self.nms = _check_nms(
            nms or {"score_threshold": 0.25, "iou_threshold": 0.7, "max_detections": 100}, "nms"
        )
        self.eval_nms = _check_nms(
            eval_nms or {"score_threshold": 0.001, "iou_threshold": 0.7, "max_detections": 100}, "eval_nms"
        )
        self.map = nn.ModuleDict(
            {
                f"{s}_": MeanAveragePrecision(
                    iou_type="bbox",
                    class_metrics=s == "test",
                    extended_summary=s == "test",
                    backend="pycocotools",
                )
                for s in STAGES
            }
        )

    def build_network(self, model: dict, in_channels: int, mean: list[float], std: list[float]) -> nn.Module:
        from cvnets.models import Normalize

        net = self.instantiate_model(model, in_channels=in_channels, num_classes=len(self.class_names))
        if not all(hasattr(net, name) for name in ("loss", "decode")):
            raise ConfigError(
                f"model {model.get('_target_')!r} is not a detection model (needs loss and decode)"
            )
        return nn.Sequential(Normalize(mean, std), net)

    def detect(self, x: torch.Tensor, nms: dict, out: Any = None) -> tuple[torch.Tensor, torch.Tensor]:
        """(detections (N, max_det, 6), counts (N,)) of a batch in input pixels; `out`: the network's
        output on `x` when the caller already has it."""
        meta = getattr(self.net, "metadata", None)
        if meta is not None:  # an exported graph (eval.py on .onnx): its own NMS made them final
            if meta.get("cvnets.end_to_end") != "true":
                raise ConfigError(
                    "eval.py scores end-to-end ONNX files (NMS inside); this one has raw boxes and scores "
                    "(module.export_nms=false): evaluate its .ckpt instead"
                )
            dets = self.net(x)
            return dets, (dets[..., 4] > 0).sum(1)  # padding rows score 0; real ones above the threshold
        return select(*self.net[1].decode(self(x) if out is None else out), **nms)

    def step(self, batch: Any, stage: str) -> torch.Tensor:
        x, targets = batch
        out = None
        if hasattr(self.net, "metadata"):  # an ONNX file has no loss to report
            loss = torch.zeros((), device=x.device)
        else:
            out = self(x)
            loss, parts = self.net[1].loss(out, targets)
            for name, value in parts.items():
                self.log_loss(stage, value, len(x), name=f"loss_{name}")
        self.log_loss(stage, loss, len(x))
        if stage in STAGES:
            dets, counts = self.detect(x, self.eval_nms, out)  # the same forward pass as the loss
            self.map[f"{stage}_"].update(*_in_image_coordinates(dets, counts, targets))
        return loss

    def log_epoch(self, stage: str) -> None:
        metric = self.map[f"{stage}_"]
        result = metric.compute()
        for key in COCO_KEYS:
            self.log(f"{stage}/{key}", result[key].float(), prog_bar=key == "map")
        if stage == "test":
            classes = result["classes"].reshape(-1).tolist()
            for c, ap in zip(classes, result["map_per_class"].reshape(-1).tolist(), strict=True):
                self.log(f"test/ap_{self.class_names[int(c)]}", ap)
            # precision (IoU thresholds, 101 recall points, classes, areas, max dets): IoU 0.5, all, 100
            precision = result["precision"][0, :, :, 0, -1].clamp_min(0).cpu()
            recall = torch.linspace(0, 1, precision.shape[0])
            self.pr_curves = {
                self.class_names[int(c)]: (recall, precision[:, k]) for k, c in enumerate(classes)
            }
        metric.reset()

    def export_spec(self, examples: list[torch.Tensor]) -> ExportSpec:
        model = self.net[1]
        metadata = {
            **self.base_metadata(),
            "cvnets.strides": json.dumps(list(getattr(model, "strides", ()))),
            "cvnets.nms": json.dumps(self.nms),
            "cvnets.letterbox_fill": str(LETTERBOX_FILL),
            "cvnets.end_to_end": json.dumps(bool(self.hparams.export_nms)),
        }
        if not self.hparams.export_nms:
            return ExportSpec(
                module=_Raw(self.net, model.decode),
                output_names=["boxes", "scores"],
                dynamic_axes={"image": {0: "batch"}, "boxes": {0: "batch"}, "scores": {0: "batch"}},
                metadata=metadata,
                check=lambda t, o: None,
                examples=examples,
            )
        return ExportSpec(
            module=_EndToEnd(self.net, model.decode, self.nms),
            output_names=["detections", "num_detections"],
            dynamic_axes={"image": {0: "batch"}, "detections": {0: "batch"}, "num_detections": {0: "batch"}},
            metadata=metadata,
            check=lambda torch_out, ort_out: check_detections(torch_out, ort_out, self.nms),
            examples=examples,
            elementwise=False,
        )

    @torch.no_grad()
    def save_pictures(self, output_dir: Path, datamodule: L.LightningDataModule) -> list[Path]:
        test = datamodule.dataset("test")
        items = [test[i] for i in range(min(8, len(test)))]
        x = torch.stack([im for im, _ in items]).to(self.device)
        dets, counts = self.detect(x, self.nms)
        panel = detection_panel(x.cpu(), [t for _, t in items], dets.cpu(), counts.cpu(), self.class_names)
        paths = [save_png(panel, output_dir / "test_predictions.png")]
        curves = getattr(self, "pr_curves", None)
        if curves:
            paths.append(save_png(precision_recall_image(curves), output_dir / "precision_recall.png"))
        return paths


def _in_image_coordinates(dets, counts, targets) -> tuple[list[dict], list[dict]]:
    """Predictions and targets as MeanAveragePrecision takes them, letterboxing undone."""
    preds, gts = [], []
    for d, k, t in zip(dets, counts.tolist(), targets, strict=True):
        scale, px, py = t["letterbox"].tolist()
        shift = torch.tensor([px, py, px, py], device=d.device)
        d = d[:k]
        h, w = t["orig_size"].tolist()
        limit = torch.tensor([w, h, w, h], dtype=d.dtype, device=d.device)
        boxes = torch.minimum(((d[:, :4] - shift) / scale).clamp_min(0), limit)  # as the runtime clips them
        preds.append({"boxes": boxes, "scores": d[:, 4], "labels": d[:, 5].long()})
        gts.append(
            {
                "boxes": (t["boxes"].to(d.device) - shift) / scale,
                "labels": t["labels"].to(d.device),
                "iscrowd": t["crowd"].to(d.device).long(),
            }
        )
    return preds, gts


def check_detections(torch_out: list[np.ndarray], ort_out: list[np.ndarray], nms: dict) -> None:
    """ONNX Runtime's detections must be PyTorch's: each detection of one met by one of the other of the
    same class with box IoU >= 0.99 and a score within 1e-4 (order may differ), so the counts agree.

    Only ties may resolve either way, as they do between any two NMS implementations: a detection whose
    score is within 1e-4 of the score threshold, or of an overlapping (IoU > the NMS threshold) detection
    of the same class on the other side, which NMS may have kept in its place.
    """
    (t_det, t_num), (o_det, o_num) = torch_out, ort_out
    for i, (tk, ok) in enumerate(zip(t_num.tolist(), o_num.tolist(), strict=True)):
        t, o = torch.from_numpy(t_det[i, :tk]), torch.from_numpy(o_det[i, :ok])
        for name, a, b in (("PyTorch", t, o), ("ONNX Runtime", o, t)):
            iou = box_iou(a[:, :4], b[:, :4])
            same = (a[:, None, 5] == b[None, :, 5]) & (
                (a[:, None, 4] - b[None, :, 4]).abs() <= MAX_SCORE_DIFF
            )
            matched = ((iou >= MIN_BOX_IOU) & same).any(1)
            tie = ((iou > nms["iou_threshold"]) & same).any(1) | (
                a[:, 4] <= nms["score_threshold"] + MAX_SCORE_DIFF
            )
            bad = (~matched & ~tie).nonzero().flatten()
            if len(bad):
                raise CvnetsError(
                    f"ONNX export check failed: image {i}: {name}'s detection {a[int(bad[0])].tolist()} "
                    f"has no match (same class, box IoU >= {MIN_BOX_IOU}, score within {MAX_SCORE_DIFF}); "
                    f"detections per image: PyTorch {t_num.tolist()}, ONNX Runtime {o_num.tolist()}"
                )
