"""Optical flow at deployment: pairs of frames through the graph, `.flo` files and the colour wheel.

    model = load_model("model.onnx")
    result = estimate(model, image1, image2)         # result["flow"]: float32 (H, W, 2), pixels
    write_flo("pair.flo", result["flow"]); flow_to_color(result["flow"])  # uint8 (H, W, 3)
    estimator = model.stream()                       # consecutive frames of a video or folder
    for name, frame in read_frames("video.mp4"):
        result = estimator.apply(frame)              # None for the first frame

Frames of any size are padded (edge replication) to the graph's size multiple and the flow cropped back.
A pair larger than the frames the model was trained on is read at the scale its motion asks for
(`rescaled_flow`, the same code in eval.py), since a network trained on motions of a few dozen pixels
misreads the larger ones that come with larger frames.
`.flo` (Middlebury) I/O lives here, numpy only, and the training data readers use it too.
"""

import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from cvnets.errors import CvnetsError, DataError
from cvnets.runtime.images import ImageLike, pad_to_multiple, rgb_frame
from cvnets.runtime.metadata import PREFIX, ModelInfo

INPUTS = ("image1", "image2")
RESCALE_KEY = PREFIX + "rescale_motion"  # metadata: `rescaled_flow`'s motion (fraction of the training width)
SNAP = 1.15  # a second reading only where it is at least 15% larger than the first
OUTPUTS = ("flow",)
FLO_MAGIC = 202021.25  # "PIEH" read as a little-endian float32
UNKNOWN_FLOW = 1e9  # Middlebury: |u| or |v| at least this marks a pixel without ground truth


# ------------------------------------------------------------------------------------------------ .flo
def read_flo(path: str | os.PathLike) -> np.ndarray:
    """A Middlebury `.flo` file as float32 (H, W, 2); unknown pixels stay >= 1e9 (see `flo_valid`)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as e:
        raise DataError(f"{path}: cannot read ({e})") from e
    if len(data) < 12:
        raise DataError(f"{path}: {len(data)} bytes, too short for a .flo header (12 bytes)")
    magic = np.frombuffer(data, "<f4", 1)[0]
    if magic != np.float32(FLO_MAGIC):
        raise DataError(f"{path}: not a .flo file (magic number {magic!r}, expected {FLO_MAGIC})")
    w, h = (int(v) for v in np.frombuffer(data, "<i4", 2, offset=4))
    if not (0 < w < 100_000 and 0 < h < 100_000):
        raise DataError(f"{path}: invalid .flo size {w}x{h}")
    expected = 12 + 8 * w * h
    if len(data) != expected:
        raise DataError(f"{path}: a {w}x{h} .flo has {expected} bytes, this file has {len(data)}")
    return np.frombuffer(data, "<f4", 2 * w * h, offset=12).reshape(h, w, 2).copy()


def write_flo(path: str | os.PathLike, flow: np.ndarray) -> Path:
    """Write float (H, W, 2) flow as a Middlebury `.flo` file."""
    flow = np.asarray(flow, np.float32)
    if flow.ndim != 3 or flow.shape[2] != 2:
        raise ValueError(f"flow must be (H, W, 2), got shape {flow.shape}")
    h, w = flow.shape[:2]
    path = Path(path)
    path.write_bytes(
        np.array([FLO_MAGIC], "<f4").tobytes()
        + np.array([w, h], "<i4").tobytes()
        + flow.astype("<f4").tobytes()
    )
    return path


def flo_valid(flow: np.ndarray) -> np.ndarray:
    """bool (H, W): pixels with ground truth (finite and |u|, |v| below Middlebury's 1e9 unknown value)."""
    return np.isfinite(flow).all(2) & (np.abs(flow) < UNKNOWN_FLOW).all(2)


# ---------------------------------------------------------------------------------------- colour wheel
def _color_wheel() -> np.ndarray:
    """The Middlebury colour wheel (Baker et al. 2011): 55 hues, red-yellow-green-cyan-blue-magenta."""
    segments = [(15, (255, 0, 0), (255, 255, 0)), (6, (255, 255, 0), (0, 255, 0)),
                (4, (0, 255, 0), (0, 255, 255)), (11, (0, 255, 255), (0, 0, 255)),
                (13, (0, 0, 255), (255, 0, 255)), (6, (255, 0, 255), (255, 0, 0))]  # fmt: skip
    rows = []
    for n, a, b in segments:
        t = np.arange(n, dtype=np.float64)[:, None] / n
        rows.append(np.array(a) + t * (np.array(b) - np.array(a)))
    return np.concatenate(rows) / 255.0


_WHEEL = _color_wheel()


def flow_to_color(flow: np.ndarray, max_flow: float | None = None) -> np.ndarray:
    """uint8 (H, W, 3): hue = direction, saturation = magnitude / `max_flow` (default: this field's
    largest valid magnitude, so colours compare within one picture; pass one value to compare several).
    Pixels without ground truth are black."""
    flow = np.asarray(flow, np.float64)
    valid = flo_valid(flow)
    u, v = np.where(valid, flow[..., 0], 0), np.where(valid, flow[..., 1], 0)
    rad = np.hypot(u, v)
    if max_flow is None:
        max_flow = float(rad.max()) if rad.size else 1.0
    rad = rad / max(max_flow, 1e-9)
    angle = np.arctan2(-v, -u) / np.pi  # in [-1, 1]
    position = (angle + 1) / 2 * (len(_WHEEL) - 1)
    k0 = np.floor(position).astype(int)
    k1 = (k0 + 1) % len(_WHEEL)
    f = (position - k0)[..., None]
    colour = (1 - f) * _WHEEL[k0] + f * _WHEEL[k1]
    r = rad[..., None]
    colour = np.where(r <= 1, 1 - r * (1 - colour), colour * 0.75)  # beyond max_flow: darker
    colour[~valid] = 0
    return np.rint(colour * 255).clip(0, 255).astype(np.uint8)


# ------------------------------------------------------------------------------------------- inference
def check(info: ModelInfo) -> None:
    if info.size_multiple is None:
        raise CvnetsError(f"{info.path}: a flow model needs metadata '{PREFIX}size_multiple'")
    if info.channels != 3:
        raise CvnetsError(f"{info.path}: a flow model takes RGB frames ('{PREFIX}input_channels' 3)")


def as_array(image: ImageLike) -> np.ndarray:
    """Any ImageLike as float32 (3, H, W) in [0, 1]."""
    return rgb_frame(image).transpose(2, 0, 1).astype(np.float32) * np.float32(1 / 255)


def estimate(
    model: Any, image1: ImageLike, image2: ImageLike, rescale_motion: float | None = None
) -> dict[str, Any]:
    """The flow from `image1` to `image2` (same size): `flow` float32 (H, W, 2) in pixels, and magnitudes.
    `rescale_motion`: `rescaled_flow`'s motion, None for the model's own (its metadata), 0 for full size."""
    a, b = as_array(image1), as_array(image2)
    if a.shape != b.shape:
        raise CvnetsError(f"the two frames differ in size: {a.shape[1:]} and {b.shape[1:]}")
    return _run(model, a, b, rescale_motion)


def _run(model: Any, a: np.ndarray, b: np.ndarray, motion: float | None = None) -> dict[str, Any]:
    def run(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        h, w = x.shape[1:]
        m = model.info.size_multiple or 1
        feed = {name: pad_to_multiple(z, m)[None] for name, z in zip(INPUTS, (x, y), strict=True)}
        return np.ascontiguousarray(model.run(feed)["flow"][0, :, :h, :w].transpose(1, 2, 0))

    if motion is None:
        motion = float(model.info.props.get(RESCALE_KEY, 0))
    flow = rescaled_flow(run, a, b, model.info.input_size, motion)
    magnitude = np.hypot(flow[..., 0], flow[..., 1])
    return {"flow": flow, "mean_magnitude": float(magnitude.mean()), "max_magnitude": float(magnitude.max())}


def rescaled_flow(
    run: Callable[[np.ndarray, np.ndarray], np.ndarray],
    a: np.ndarray,
    b: np.ndarray,
    train_size: tuple[int, int],
    motion: float,
) -> np.ndarray:
    """Flow (H, W, 2) in pixels of the pair `a`, `b` (float32 (3, H, W)), read at the scale its motion
    asks for.

    `run(x, y)` is the network on one pair at its own size. A pair of at most the training frames' area
    (`train_size` (H, W)), or `motion` 0, is read as it is. A larger one is read first at the training
    area; if its 95th-percentile motion, at a scale s, would be `motion` x the training width (the
    generator's motions are fractions of the width), and s is at least 15% above the first reading's, it
    is read again at s (never above full size). Frames are resized with PIL's bilinear filter (widened when
    shrinking), the flow back with it and its vectors multiplied by the size ratio. Large motions in large
    frames are then read where the model was trained to see them, small ones at full detail (measured in
    docs/BENCHMARKS.md, optical flow); the same idea as RIFE's half-resolution flow for UHD video.
    """
    if not rescales(a.shape[1:], train_size, motion):
        return run(a, b)
    h, w = a.shape[1:]
    first = float(np.sqrt(train_size[0] * train_size[1] / (h * w)))
    flow = _at_scale(run, a, b, first)
    p95 = float(np.percentile(np.hypot(flow[..., 0], flow[..., 1]), 95))
    scale = min(1.0, motion * train_size[1] / max(p95, 1e-6))
    return _at_scale(run, a, b, scale) if scale >= first * SNAP else flow


def rescales(size: tuple[int, int], train_size: tuple[int, int], motion: float) -> bool:
    """Whether `rescaled_flow` reads a pair of `size` (H, W) at another scale than its own."""
    return motion > 0 and size[0] * size[1] > train_size[0] * train_size[1]


def _at_scale(run: Callable, a: np.ndarray, b: np.ndarray, scale: float) -> np.ndarray:
    h, w = a.shape[1:]
    sh, sw = max(1, round(h * scale)), max(1, round(w * scale))
    if (sh, sw) == (h, w):
        return run(a, b)
    flow = _resize(run(_resize(a, sh, sw), _resize(b, sh, sw)).transpose(2, 0, 1), h, w)
    flow[0] *= w / sw
    flow[1] *= h / sh
    return np.ascontiguousarray(flow.transpose(1, 2, 0))


def _resize(x: np.ndarray, h: int, w: int) -> np.ndarray:
    """float32 (C, H, W) -> (C, h, w), each channel with PIL's bilinear filter."""
    channels = (Image.fromarray(np.ascontiguousarray(c, np.float32)) for c in x)
    return np.stack([np.asarray(c.resize((w, h), Image.BILINEAR)) for c in channels])


class FlowStream:
    """Consecutive frames: `apply(frame)` returns the flow from the previous frame (None for the first)."""

    def __init__(self, model: Any) -> None:
        self.model = model
        self.previous: np.ndarray | None = None

    def reset(self) -> None:
        self.previous = None

    def apply(self, image: ImageLike) -> dict[str, Any] | None:
        frame = as_array(image)
        previous, self.previous = self.previous, frame
        if previous is None:
            return None
        if previous.shape != frame.shape:
            raise CvnetsError(f"frame size changed from {previous.shape[1:]} to {frame.shape[1:]}")
        return _run(self.model, previous, frame)


def stream(model: Any) -> FlowStream:
    return FlowStream(model)


def summarize(result: Mapping[str, Any]) -> str:
    """`mean |flow| 3.21 px, max 12.40 px`: the part of the CLI's per-pair line after the frame name."""
    return f"mean |flow| {result['mean_magnitude']:.2f} px, max {result['max_magnitude']:.2f} px"


def render(
    result: Mapping[str, Any], image: Image.Image | np.ndarray, info: ModelInfo
) -> dict[str, Image.Image]:
    """`flow`: the colour-coded flow (Middlebury wheel, saturated at this pair's largest motion);
    `overlay`: the second frame blended with it, for the output video."""
    colour = flow_to_color(result["flow"])
    frame = rgb_frame(image).astype(np.float32)
    overlay = np.rint(0.4 * frame + 0.6 * colour).astype(np.uint8)
    return {"flow": Image.fromarray(colour), "overlay": Image.fromarray(overlay)}


def write(result: Mapping[str, Any], folder: Path, number: int) -> dict[str, str]:
    """The result's own file: `flow<number>.flo` (beside the `flow<number>.png` picture)."""
    return {"flo": str(write_flo(folder / f"flow{number:06d}.flo", result["flow"]))}
