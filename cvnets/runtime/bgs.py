"""Background subtraction at deployment: frames stream through the background model and the graph.

    model = load_model("model.onnx")
    subtractor = model.stream()                      # a BackgroundSubtractor, one per video
    for name, frame in read_frames("video.mp4"):
        result = subtractor.apply(frame)             # result["mask"]: uint8 (H, W), 0 or 255

The background model (`cvnets.runtime.background`) is the one training and evaluation used; frames of any
size are padded (edge replication) to the graph's size multiple and the outputs cropped back.
"""

from collections.abc import Mapping
from typing import Any

import numpy as np
from PIL import Image

from cvnets.errors import CvnetsError
from cvnets.runtime.background import BackgroundModel
from cvnets.runtime.images import ImageLike, pad_to_multiple, rgb_frame
from cvnets.runtime.metadata import PREFIX, ModelInfo

INPUTS = ("frame", "empty_background", "recent_background")
OUTPUTS = ("probability", "mask")
OVERLAY = np.array([255, 40, 40], np.float32)


def check(info: ModelInfo) -> None:
    if info.size_multiple is None:
        raise CvnetsError(f"{info.path}: a bgs model needs metadata '{PREFIX}size_multiple'")
    if info.channels != 3:
        raise CvnetsError(f"{info.path}: a bgs model takes RGB frames ('{PREFIX}input_channels' 3)")


class BackgroundSubtractor:
    """One video's stream: `apply(frame)` in order, a result per frame; `reset()` before another video."""

    def __init__(self, model: Any) -> None:
        self.model = model
        self.multiple = model.info.size_multiple or 1
        self.background = BackgroundModel()

    def reset(self) -> None:
        self.background.reset()

    def apply(self, image: ImageLike) -> dict[str, Any]:
        """The frame's foreground: `mask` uint8 (H, W) 0/255, `probability` float32 (H, W) and counts."""
        frame = rgb_frame(image)
        h, w = frame.shape[:2]
        empty, recent = self.background.step(frame)
        # contiguous (1, 3, H, W) float32 arrays, which ONNX Runtime takes without a copy
        chw = np.ascontiguousarray(frame.transpose(2, 0, 1)) * np.float32(1.0 / 255.0)
        arrays = (chw, *(np.ascontiguousarray(b.transpose(2, 0, 1)) for b in (empty, recent)))
        feed = {name: pad_to_multiple(a, self.multiple)[None] for name, a in zip(INPUTS, arrays, strict=True)}
        outputs = self.model.run(feed)
        mask = np.ascontiguousarray(outputs["mask"][0, 0, :h, :w])
        probability = np.ascontiguousarray(outputs["probability"][0, 0, :h, :w])
        count = int(np.count_nonzero(mask))
        return {
            "mask": mask,
            "probability": probability,
            "foreground_pixels": count,
            "foreground_fraction": count / float(h * w),
        }


def stream(model: Any) -> BackgroundSubtractor:
    return BackgroundSubtractor(model)


def summarize(result: Mapping[str, Any]) -> str:
    """`foreground=1234 (1.61%)`: the part of the CLI's per-frame line after the frame name."""
    return f"foreground={result['foreground_pixels']} ({result['foreground_fraction']:.2%})"


def render(
    result: Mapping[str, Any], image: Image.Image | np.ndarray, info: ModelInfo
) -> dict[str, Image.Image]:
    """`mask`: the 0/255 mask (CDnet's result format); `overlay`: the frame with the foreground in red."""
    mask = result["mask"]
    rgb = rgb_frame(image).astype(np.float32)
    alpha = (mask > 0)[..., None] * np.float32(0.55)
    overlay = np.rint(rgb + alpha * (OVERLAY - rgb)).astype(np.uint8)
    return {"mask": Image.fromarray(mask), "overlay": Image.fromarray(overlay)}
