"""Classification: images framed as the model was trained (resized, or MNIST-framed digits);
`probabilities` (N, C) -> a result per image."""

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from PIL import Image

from cvnets.errors import CvnetsError
from cvnets.runtime.framing import BOX, FIELD, frame_digit
from cvnets.runtime.images import to_array, to_pil
from cvnets.runtime.metadata import ModelInfo

OUTPUTS = ("probabilities",)


def prepare(image: Image.Image, info: ModelInfo) -> np.ndarray:
    """The image, whatever its size, at the input size the model was trained at (see `frame_input`)."""
    return frame_input(image, info.framing, info.channels, info.input_size)


def frame_input(image: Image.Image, framing: str, channels: int, size: tuple[int, int]) -> np.ndarray:
    """float32 (channels, H, W) in [0, 1]; eval.py's folder reader calls it too, so both read alike.

    `framing` resize: resized (bilinear). digit: MNIST-framed (light ink on black, the digit scaled into
    a box of 20/28 of the input and centred by mass), whatever its polarity, position, size and light.
    """
    if framing == "digit":
        h, w = size
        side = min(h, w)
        framed = frame_digit(to_array(image, 1)[0], side, round(side * BOX / FIELD))
        return framed[None] if (h, w) == (side, side) else to_array(to_pil(framed), 1, (h, w))
    return to_array(image, channels, size)


def decode(
    outputs: Mapping[str, np.ndarray], info: ModelInfo, sizes: Sequence[tuple[int, int]]
) -> list[dict[str, Any]]:
    """Top class, its name and probability, and every class's probability, per image (sizes are unused)."""
    probabilities = outputs["probabilities"]
    if probabilities.ndim != 2 or probabilities.shape[1] != len(info.class_names):
        raise CvnetsError(
            f"{info.path}: output 'probabilities' has shape {probabilities.shape}, "
            f"but the metadata names {len(info.class_names)} classes"
        )
    results = []
    for row in probabilities:
        index = int(np.argmax(row))
        results.append(
            {
                "class_index": index,
                "class_name": info.class_names[index],
                "probability": float(row[index]),
                "probabilities": [float(p) for p in row],
            }
        )
    return results


def summarize(result: Mapping[str, Any]) -> str:
    """`<class_name>\\t<probability>`: the part of the CLI's per-image line after the file name."""
    return f"{result['class_name']}\t{result['probability']:.4f}"
