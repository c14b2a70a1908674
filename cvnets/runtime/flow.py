"""Optical flow at deployment: pairs of frames through the graph, `.flo` files and the colour wheel.

    model = load_model("model.onnx")
    result = estimate(model, image1, image2)         # result["flow"]: float32 (H, W, 2), pixels
    write_flo("pair.flo", result["flow"]); flow_to_color(result["flow"])  # uint8 (H, W, 3)
    estimator = model.stream()                       # consecutive frames of a video or folder
    for name, frame in read_frames("video.mp4"):
        result = estimator.apply(frame)              # None for the first frame

Frames of any size are padded (edge replication) to the graph's size multiple and the flow cropped back.
`.flo` (Middlebury) I/O lives here, numpy only, and the training data readers use it too.
"""

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from cvnets.errors import CvnetsError, DataError
from cvnets.runtime.images import ImageLike, pad_to_multiple, rgb_frame
from cvnets.runtime.metadata import PREFIX, ModelInfo

INPUTS = ("image1", "image2")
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


def estimate(model: Any, image1: ImageLike, image2: ImageLike) -> dict[str, Any]:
    """The flow from `image1` to `image2` (same size): `flow` float32 (H, W, 2) in pixels, and magnitudes."""
    a, b = as_array(image1), as_array(image2)
    if a.shape != b.shape:
        raise CvnetsError(f"the two frames differ in size: {a.shape[1:]} and {b.shape[1:]}")
    return _run(model, a, b)


def _run(model: Any, a: np.ndarray, b: np.ndarray) -> dict[str, Any]:
    h, w = a.shape[1:]
    m = model.info.size_multiple or 1
    feed = {name: pad_to_multiple(x, m)[None] for name, x in zip(INPUTS, (a, b), strict=True)}
    flow = np.ascontiguousarray(model.run(feed)["flow"][0, :, :h, :w].transpose(1, 2, 0))
    magnitude = np.hypot(flow[..., 0], flow[..., 1])
    return {"flow": flow, "mean_magnitude": float(magnitude.mean()), "max_magnitude": float(magnitude.max())}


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
