"""Background subtraction: a scene-independent CNN on (frame, empty background, recent background), scored
with CDnet 2014's metrics, and the classical methods scored by the very same code (`method=...`)."""

import copy
import csv
import functools
import math
import time
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from cvnets.classical.bgs import make_method
from cvnets.data.formats.cdnet import MOTION, OUTSIDE_ROI, STATIC
from cvnets.errors import ConfigError, CvnetsError
from cvnets.metrics.cdnet import CDnetMetrics
from cvnets.models import Normalize, is_channels_last
from cvnets.tasks.base import ExportSpec, VisionTask, resized_examples
from cvnets.visualize import bgs_panel, save_png

INPUT_NAMES = ["frame", "empty_background", "recent_background"]
OUTPUT_NAMES = ["logits", "probability", "mask"]
STAGES = ("val", "test")
MIN_AGREEMENT = 0.9999  # fraction of pixels whose 0/255 mask ONNX Runtime and PyTorch must agree on
CUE_SCALE = 4.0  # the cues' factor (a 64-level difference is about 1)


def box_max(x: torch.Tensor, r: int) -> torch.Tensor:
    """Max of x over the (2r + 1)^2 window around each pixel (clipped at the border). PyTorch: a row pass
    and a column pass over shifted slices, each window built by doubling (a 7-wide max in 3 maxima, not 6):
    over 10x faster on CPU than its max_pool2d at stride 1. The ONNX graph: MaxPool, which ONNX Runtime runs
    faster than the slices. Both exact, so they agree."""
    if torch.onnx.is_in_onnx_export():
        return F.max_pool2d(x, 2 * r + 1, 1, r)
    rows = _window_max(F.pad(x, (r, r, 0, 0), mode="replicate"), 2 * r + 1, 3)  # edge copies never
    return _window_max(F.pad(rows, (0, 0, r, r), mode="replicate"), 2 * r + 1, 2)  # exceed the window's max


def _window_max(x: torch.Tensor, n: int, dim: int) -> torch.Tensor:
    """Max over each n consecutive elements along `dim` (length L -> L - n + 1)."""
    k = 1  # x[i] holds the max over a window of k
    while 2 * k <= n:
        x = torch.maximum(x.narrow(dim, 0, x.shape[dim] - k), x.narrow(dim, k, x.shape[dim] - k))
        k *= 2
    if k < n:  # two overlapping windows of k cover n
        x = torch.maximum(
            x.narrow(dim, 0, x.shape[dim] - (n - k)), x.narrow(dim, n - k, x.shape[dim] - (n - k))
        )
    return x


def channel_max(x: torch.Tensor) -> torch.Tensor:
    """x.amax(1, keepdim=True). In the ONNX graph: the channels split and compared in pairs, which ONNX
    Runtime runs in a third of the time of its ReduceMax over 3 channels (0.15 against 0.4 ms at 320x240)."""
    if torch.onnx.is_in_onnx_export():
        return functools.reduce(torch.maximum, x.split(1, 1))
    return x.amax(1, keepdim=True)


def channel_sum(x: torch.Tensor) -> torch.Tensor:
    """x.sum(1, keepdim=True); in the ONNX graph pairwise adds of the channels, as for `channel_max`."""
    if torch.onnx.is_in_onnx_export():
        return functools.reduce(torch.add, x.split(1, 1))
    return x.sum(1, keepdim=True)


def _cat_channels_last(parts: list[torch.Tensor]) -> torch.Tensor:
    """torch.cat(parts, 1) in channels_last. Concatenated into a channels_last tensor rather than converted
    after the concatenation: one pass over the step's largest tensor instead of two (a batch of 96 bgs frames
    in bf16: 49 ms against 80). `out=` has no autograd, so inputs that need gradients take the two passes."""
    if torch.onnx.is_in_onnx_export() or any(p.requires_grad for p in parts):
        return torch.cat(parts, 1).contiguous(memory_format=torch.channels_last)
    first = parts[0]
    shape = (first.shape[0], sum(p.shape[1] for p in parts), *first.shape[2:])
    out = torch.empty(shape, dtype=first.dtype, device=first.device, memory_format=torch.channels_last)
    return torch.cat(parts, 1, out=out)


class StackedInputs(nn.Module):
    """(frame, empty, recent) images in [0, 1] -> each normalized, stacked with the cues below -> the network.

    With `signed`, three more: frame - empty background per colour channel (x4). The network could form
    them from the normalized images, but given directly they let it pool evidence over an object that
    differs from the background by a few grey levels (camouflage, haze, night): signed sensor noise
    averages out over an area, the absolute differences below keep a bias of ~0.8 sigma. With
    `differences`, two more channels: the largest absolute difference over the colour channels of
    the frame from each background (x4, so a 64-level difference is about 1), the cue every classical
    method thresholds, given to the network directly rather than learnt. With `distortion`, two more: the
    colour distortion from each background, |frame - a * background| with the brightness ratio `a` that
    fits best (Horprasert et al. 1999), the cue classical shadow detectors use: near zero where a shadow or
    a change of light only scales the background, large where an object's colour differs. Multiplicative
    relations like this one are hard for a small network to learn from the raw images. With
    `envelope_radius` r > 0, one more: how far the frame's colour lies outside the range the two
    backgrounds take over the (2r + 1)^2 pixels around it (per colour channel, the largest excess), near
    zero where the camera shook by up to r pixels or leaves and water move within the window
    (cameraJitter, dynamicBackground, waving trees), the neighbourhood matching ViBe and its successors
    do. One range for both backgrounds costs half of one each and scored the same (docs/BENCHMARKS.md).
    """

    def __init__(
        self,
        normalize: nn.Module,
        net: nn.Module,
        differences: bool = True,
        distortion: bool = True,
        envelope_radius: int = 3,
        signed: bool = True,
    ) -> None:
        super().__init__()
        self.normalize, self.net, self.differences, self.distortion = normalize, net, differences, distortion
        self.radius, self.signed = envelope_radius, signed
        self.folded = False  # True in the copy `for_export` makes

    @staticmethod
    def channels(
        image_channels: int, differences: bool, distortion: bool, envelope_radius: int, signed: bool
    ) -> int:
        c = image_channels
        return (3 + int(signed)) * c + 2 * (int(differences) + int(distortion)) + int(envelope_radius > 0)

    def forward(self, frame: torch.Tensor, empty: torch.Tensor, recent: torch.Tensor) -> torch.Tensor:
        # The input stage runs NCHW (a channel max or sum is then a pass over three planes) and hands the
        # first conv the layout and, under autocast, the dtype it would convert to anyway: the stacked
        # channels are the largest tensor of the step, and cast before the concat they are written once
        # at half the size (the conv's result is the same to the bit; docs/BENCHMARKS.md).
        images = (frame, empty, recent) = tuple(x.contiguous() for x in (frame, empty, recent))
        if self.folded:  # `for_export`: the first conv holds 1/std, CUE_SCALE and the signed differences
            parts = [x - self.normalize.mean for x in images] + self.cues(*images)
        else:
            parts = [self.normalize(x) for x in images]
            if self.signed:
                parts.append(CUE_SCALE * (frame - empty))
            parts += [CUE_SCALE * cue for cue in self.cues(*images)]
        device = frame.device.type
        if torch.is_autocast_enabled(device):
            parts = [part.to(torch.get_autocast_dtype(device)) for part in parts]
        conv = getattr(self.net, "input_conv", None)
        if isinstance(conv, nn.Conv2d) and is_channels_last(conv.weight):  # written once in the layout
            return self.net(_cat_channels_last(parts))  # the conv would convert to in both passes
        return self.net(torch.cat(parts, 1))

    def cues(self, frame: torch.Tensor, empty: torch.Tensor, recent: torch.Tensor) -> list[torch.Tensor]:
        """The one-channel cues (differences, distortion, envelope), before their factor CUE_SCALE."""
        parts = []
        if self.differences:
            parts += [channel_max((frame - bg).abs()) for bg in (empty, recent)]
        if self.distortion:
            for bg in (empty, recent):  # a: least-squares brightness ratio, kept finite on black pixels
                ratio = channel_sum(frame * bg) / (channel_sum(bg * bg) + 1e-3)
                parts.append(channel_max((frame - ratio.clamp(0, 2) * bg).abs()))
        if self.radius > 0:  # lo <= hi, so at most one of frame - hi and lo - frame is positive
            hi = box_max(torch.maximum(empty, recent), self.radius)
            lo = -box_max(-torch.minimum(empty, recent), self.radius)
            parts.append(channel_max(torch.maximum(frame - hi, lo - frame)).relu())
        return parts

    def for_export(self) -> "StackedInputs":
        """A copy for the ONNX graph that computes the same logits in fewer full-resolution passes.

        Everything linear before the first conv moves into its weights: the normalization's 1/std, the
        cues' CUE_SCALE and the signed differences (CUE_SCALE * (frame - empty) is a difference of the
        centred images). The conv then reads the centred images and the raw cues, 3 c + cues channels
        instead of 4 c + cues. Exact up to float rounding, borders included: the zero padding of every
        channel it replaces is still zero. With `channel_max` and `channel_sum`, ONNX Runtime reads a
        320x240 frame in ~17% less time (docs/BENCHMARKS.md). A network without a plain zero-padded
        first conv (`input_conv`) is exported as it is.
        """
        conv = getattr(self.net, "input_conv", None)
        if not isinstance(conv, nn.Conv2d) or conv.padding_mode != "zeros" or conv.groups != 1:
            return self  # nothing to fold into: the graph computes the inputs as training does
        c = self.normalize.mean.shape[1]
        w = conv.weight.detach()
        inv = 1.0 / self.normalize.std.view(1, c, 1, 1)
        on_frame, on_empty, on_recent = (w[:, i * c : (i + 1) * c] * inv for i in range(3))
        rest = w[:, 3 * c :]
        if self.signed:
            on_signed, rest = CUE_SCALE * rest[:, :c], rest[:, c:]
            on_frame, on_empty = on_frame + on_signed, on_empty - on_signed
        weight = torch.cat([on_frame, on_empty, on_recent, CUE_SCALE * rest], 1)
        new = copy.deepcopy(conv)
        new.in_channels, new.weight = weight.shape[1], nn.Parameter(weight)
        folded = copy.deepcopy(self)
        folded.net.set_input_conv(new)
        folded.folded = True
        return folded


class _WithMask(nn.Module):
    """Exported graph: (frame, empty_background, recent_background) -> (logits, probability, mask).

    All (N, 1, H, W); `mask` is uint8 0/255 (probability >= threshold). `logits` come first, so eval.py
    scores an .onnx file with the same comparison as a checkpoint.
    """

    def __init__(self, net: nn.Module, threshold: float) -> None:
        super().__init__()
        self.net, self.threshold = net, threshold

    def forward(self, frame, empty, recent) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        logits = self.net(frame, empty, recent)
        probability = torch.sigmoid(logits)
        mask = (probability >= self.threshold).to(torch.uint8) * 255
        return logits, probability, mask


def relaxed_jaccard(logits: torch.Tensor, target: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """1 - soft IoU of the probabilities with the target over valid pixels (Tezcan et al. use it with BCE),
    per frame and then averaged, so a frame with one small object counts as much as one with a big one
    (CDnet's F averages videos, not pixels)."""
    p = torch.sigmoid(logits) * valid
    t = target * valid
    inter = (p * t).sum((1, 2))
    return (1 - (inter + 1) / (p.sum((1, 2)) + t.sum((1, 2)) - inter + 1)).mean()


class BackgroundSubtractionTask(VisionTask):
    """Headline `f_measure`: CDnet's F per video, averaged per category, then over the categories.

    Shadow (50), outside-ROI (85) and unknown (170) pixels are not trained on; CDnet scores shadow as
    negative and never scores 85 and 170. With `use_method(name)` the network is replaced by a classical
    method (mog2, knn, vibe, median) that sees the same frames in the same order, or by the scene-specific
    patch CNN (patch_cnn), which also sees the labels of the first frames and is not scored on them.
    """

    task_name = "bgs"
    channels_last_inputs = False  # StackedInputs works NCHW and gives the first conv NHWC

    def __init__(
        self,
        *args: Any,
        threshold: float = 0.5,
        jaccard_weight: float = 1.0,
        pos_weight: float = 1.0,
        difference_channels: bool = True,
        distortion_channels: bool = True,
        envelope_radius: int = 3,
        signed_difference_channels: bool = True,
        **kwargs: Any,
    ) -> None:
        if isinstance(envelope_radius, bool) or not isinstance(envelope_radius, int) or envelope_radius < 0:
            raise ConfigError(
                f"module.envelope_radius must be a whole number of pixels >= 0 (0: no envelope channel), "
                f"got {envelope_radius!r}"
            )
        self._differences = difference_channels  # read by build_network, which the base __init__ calls
        self._distortion = distortion_channels
        self._radius = envelope_radius
        self._signed = signed_difference_channels
        super().__init__(*args, **kwargs)
        if not 0 < threshold < 1:
            raise ConfigError(f"module.threshold must be in (0, 1), got {threshold}")
        if jaccard_weight < 0 or pos_weight <= 0:
            raise ConfigError(
                "module.jaccard_weight must be >= 0 and module.pos_weight > 0, "
                f"got {jaccard_weight} and {pos_weight}"
            )
        self.method_name: str | None = None
        self._method_params: dict[str, Any] = {}
        self._method: tuple[int, Any] | None = None
        self.metric: CDnetMetrics | None = None
        self._timing = [0, 0.0]  # frames, seconds in the network or method
        self._per_video: list[dict[str, Any]] = []  # the last test epoch's rows (videos.csv)

    def build_network(self, model: dict, in_channels: int, mean: list[float], std: list[float]) -> nn.Module:
        # Any frame size: `forward` pads to the network's size multiple and crops the logits back.
        cues = (self._differences, self._distortion, self._radius, self._signed)
        channels = StackedInputs.channels(in_channels, *cues)
        net = self.instantiate_model(model, check_size=False, in_channels=channels, num_classes=1)
        return StackedInputs(Normalize(mean, std), net, *cues)

    @property
    def size_multiple(self) -> int:
        """What H and W must divide by: the network's own, or an ONNX file's metadata."""
        inner = getattr(self.net, "net", None)
        if inner is not None and hasattr(inner, "size_multiple"):
            return int(inner.size_multiple)
        return int(getattr(self.net, "metadata", {}).get("cvnets.size_multiple", 1))

    def forward(self, frame: torch.Tensor, empty: torch.Tensor, recent: torch.Tensor) -> torch.Tensor:
        """Logits (N, H, W) for frames of any size: padded (edge) to the size multiple, cropped back."""
        h, w = frame.shape[-2:]
        m = self.size_multiple
        pad = (0, -w % m, 0, -h % m)
        if any(pad):
            frame, empty, recent = (F.pad(x, pad, mode="replicate") for x in (frame, empty, recent))
        return self.net(frame, empty, recent)[:, 0, :h, :w]

    # ------------------------------------------------------------------------------------ classical methods
    def use_method(self, name: str, **params: Any) -> None:
        """Score a classical method (or the scene-specific `patch_cnn`) instead of the network
        (eval.py task=bgs method=NAME [+method_params.KEY=VALUE])."""
        make_method(name, **params)  # an unknown name or parameter fails here, not at the first frame
        self.method_name, self._method_params = name, params

    def _apply_method(
        self, frames: torch.Tensor, labels: torch.Tensor, video: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Masks of the method, frame by frame in order (a new video starts a fresh model), and the labels
        to score them by: those of frames a method learnt from are set to 85, so they are not scored."""
        if self.trainer.world_size > 1:
            raise ConfigError(
                "classical methods run in one process (the frames of a video must come in order)"
            )
        images = (frames.permute(0, 2, 3, 1).cpu().numpy() * 255 + 0.5).astype(np.uint8)
        masks, scored = [], []
        for image, label, v in zip(images, labels.cpu().numpy(), video.tolist(), strict=True):
            if self._method is None or self._method[0] != v:
                self._method = (v, make_method(self.method_name, **self._method_params))
            masks.append(self._method[1].apply(image, label) == 255)
            scored.append(self._method[1].scored)
        if not all(scored):
            labels = labels.clone()
            labels[~torch.tensor(scored, device=labels.device)] = OUTSIDE_ROI
        return torch.from_numpy(np.stack(masks)).to(frames.device), labels

    # -------------------------------------------------------------------------------------- loop and loss
    def step(self, batch: Any, stage: str) -> torch.Tensor:
        (frame, empty, recent), labels, video = batch
        start = time.perf_counter()
        if self.method_name is not None:
            pred, labels = self._apply_method(frame, labels, video)
            loss = torch.zeros((), device=frame.device)
        else:
            logits = self(frame, empty, recent).float()
            pred = logits >= float(np.log(self.hparams.threshold / (1 - self.hparams.threshold)))
            loss = self.loss(logits, labels)
        if stage in STAGES:
            self._timing[0] += len(frame)
            self._timing[1] += time.perf_counter() - start
            self.metric.update(pred, labels, video)
        self.log_loss(stage, loss, len(frame))
        return loss

    def loss(self, logits: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
        valid = ((labels == STATIC) | (labels == MOTION)).float()
        target = (labels == MOTION).float()
        pos_weight = logits.new_tensor(self.hparams.pos_weight)
        bce = F.binary_cross_entropy_with_logits(
            logits, target, valid, reduction="sum", pos_weight=pos_weight
        )
        bce = bce / valid.sum().clamp_min(1)
        return bce + self.hparams.jaccard_weight * relaxed_jaccard(logits, target, valid)

    def _start(self, stage: str) -> None:
        ds = self.trainer.datamodule.dataset(stage)
        self.metric = CDnetMetrics(ds.video_categories).to(self.device)
        self._method, self._timing = None, [0, 0.0]

    def on_validation_epoch_start(self) -> None:
        self._start("val")

    def on_test_epoch_start(self) -> None:
        self._start("test")

    def log_epoch(self, stage: str) -> None:
        values = self.metric.compute()
        for name, value in values.items():
            if stage == "val" and name.startswith("f_measure_"):
                continue
            self.log(f"{stage}/{name}", float(value), prog_bar=name == "f_measure")
        if stage == "test" and self._timing[1] > 0:
            self.log("test/fps", self._timing[0] / self._timing[1])
        if stage == "test":
            with self.metric.sync_context():  # every process's counts, as compute() saw them
                rows = self.metric.per_video()
            names = getattr(self.trainer.datamodule.dataset(stage), "video_names", None)
            for row in rows:
                row["video"] = str(row["video"] if names is None else names[row["video"]])
            self._per_video = rows
        self.metric = None

    def save_tables(self, output_dir: Path) -> list[Path]:
        """videos.csv: CDnet's counts and metrics of every test video (empty cells where undefined), the
        per-video table CDnet's own evaluation reports; the categories and the headline average these."""
        if not self._per_video:
            return []
        path = Path(output_dir) / "videos.csv"
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(self._per_video[0]))
            writer.writeheader()
            undefined = lambda v: isinstance(v, float) and math.isnan(v)  # noqa: E731
            for row in self._per_video:
                writer.writerow({k: "" if undefined(v) else v for k, v in row.items()})
        return [path]

    # ------------------------------------------------------------------------------------------- export
    def base_metadata(self) -> dict[str, str]:
        meta = super().base_metadata()
        meta["cvnets.size_multiple"] = str(self.size_multiple)
        meta["cvnets.threshold"] = str(self.hparams.threshold)
        return meta

    def export_examples(self, inputs: tuple[torch.Tensor, ...]) -> list[tuple[torch.Tensor, ...]]:
        """Batch 1 at the data's size and batch 3 at a second size, multiples of what the net needs."""
        return resized_examples(inputs, self.size_multiple)

    def export_spec(self, examples: list[Any]) -> ExportSpec:
        if self.method_name is not None:
            raise ConfigError("a classical method has no network to export")

        def check(torch_out: list[np.ndarray], ort_out: list[np.ndarray]) -> None:
            agree = float((torch_out[2] == ort_out[2]).mean())
            if agree < MIN_AGREEMENT:
                raise CvnetsError(f"ONNX export check failed: masks agree on {agree:.4%} of pixels")

        dims = {0: "batch", 2: "height", 3: "width"}
        return ExportSpec(
            module=_WithMask(self.net.for_export(), self.hparams.threshold),
            reference=_WithMask(self.net, self.hparams.threshold),
            input_names=list(INPUT_NAMES),
            output_names=list(OUTPUT_NAMES),
            dynamic_axes={name: dims for name in INPUT_NAMES + OUTPUT_NAMES},
            metadata=self.base_metadata(),
            check=check,
            examples=examples,
        )

    @torch.no_grad()
    def save_pictures(self, output_dir: Path, datamodule: L.LightningDataModule) -> list[Path]:
        """test_predictions.png: frame | backgrounds | truth | probability | errors; a row per video."""
        ds = datamodule.dataset("test")
        per_video = getattr(ds, "cfg", None)
        step = per_video.frames if per_video is not None else max(1, len(ds) // 6)
        picks = [min(len(ds) - 1, k * step + (step * 3) // 4) for k in range(min(6, max(1, len(ds) // step)))]
        rows = []
        for i in picks:
            (frame, empty, recent), labels, _ = ds[i]
            prob = torch.sigmoid(self.eval()(frame, empty, recent)).cpu()
            rows.append((frame[0], empty[0], recent[0], labels[0], prob[0]))
        return [save_png(bgs_panel(rows), output_dir / "test_predictions.png")]
