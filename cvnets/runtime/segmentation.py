"""Segmentation: each image at its own size, padded to the size multiple; `class_map` (N, H, W) -> classes."""

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from PIL import Image

from cvnets.errors import CvnetsError
from cvnets.runtime.images import ImageLike, pad_to_multiple, to_array, to_pil, to_rgb
from cvnets.runtime.metadata import PREFIX, ModelInfo

OUTPUTS = ("class_map",)
MAX_CLASSES = 256  # class maps are returned and saved as uint8


def check(info: ModelInfo) -> None:
    """Fail at load when metadata that only segmentation needs is missing or disagrees with the classes."""
    for key, value in (("size_multiple", info.size_multiple), ("palette", info.palette)):
        if value is None:
            raise CvnetsError(f"{info.path}: a segmentation model needs metadata '{PREFIX}{key}'")
    classes = len(info.class_names)
    if len(info.palette) != classes:
        raise CvnetsError(
            f"{info.path}: metadata '{PREFIX}palette' has {len(info.palette)} colors, "
            f"but '{PREFIX}class_names' names {classes} classes"
        )
    if classes > MAX_CLASSES:
        raise CvnetsError(
            f"{info.path}: metadata '{PREFIX}class_names' names {classes} classes; "
            f"segmentation supports at most {MAX_CLASSES}"
        )


def prepare(image: Image.Image, info: ModelInfo) -> np.ndarray:
    """The image at its own size, padded to the multiple the graph needs; `decode` crops the padding off.

    Not resized, so the class map lines up pixel for pixel with the input.
    """
    assert info.size_multiple is not None  # `check` ran when the model loaded
    return pad_to_multiple(to_array(image, info.channels), info.size_multiple)


def decode(
    outputs: Mapping[str, np.ndarray], info: ModelInfo, sizes: Sequence[tuple[int, int]]
) -> list[dict[str, Any]]:
    """Per image: its uint8 class map cropped to its own (H, W), and the pixel count of each class present."""
    class_map = outputs["class_map"]
    classes = len(info.class_names)
    if class_map.ndim != 3 or len(class_map) != len(sizes):
        raise CvnetsError(
            f"{info.path}: output 'class_map' has shape {class_map.shape}, expected ({len(sizes)}, H, W)"
        )
    if class_map.size and not (class_map.min() >= 0 and class_map.max() < classes):
        raise CvnetsError(
            f"{info.path}: output 'class_map' holds class indices {class_map.min()}..{class_map.max()}, "
            f"but the metadata names {classes} classes"
        )
    results = []
    for padded, (height, width) in zip(class_map, sizes, strict=True):
        if padded.shape[0] < height or padded.shape[1] < width:
            raise CvnetsError(
                f"{info.path}: output 'class_map' is {padded.shape[0]}x{padded.shape[1]}, "
                f"smaller than its {height}x{width} input"
            )
        cropped = padded[:height, :width].astype(np.uint8)
        counts = np.bincount(cropped.ravel(), minlength=classes)
        pixels = {info.class_names[index]: int(counts[index]) for index in np.flatnonzero(counts)}
        results.append({"class_map": cropped, "class_pixels": pixels})
    return results


def summarize(result: Mapping[str, Any]) -> str:
    """`background=20000 circle=512`: the pixel count of each class present, in class order."""
    return " ".join(f"{name}={count}" for name, count in result["class_pixels"].items())


def render(result: Mapping[str, Any], image: Image.Image, info: ModelInfo) -> dict[str, Image.Image]:
    """`classes`: the class map as a single-channel image of class indices; `overlay`: it over the input."""
    assert info.palette is not None  # `check` ran when the model loaded
    class_map = result["class_map"]
    return {"classes": Image.fromarray(class_map), "overlay": overlay(image, class_map, info.palette)}


def overlay(
    image: ImageLike, class_map: np.ndarray, palette: Sequence[Sequence[int]], alpha: float = 0.5
) -> Image.Image:
    """`image` in RGB with each non-background pixel blended `alpha` of the way to its class's palette color.

    Background (class 0) keeps its own pixels, so the scene stays visible around the classes found.
    """
    rgb = np.asarray(to_rgb(to_pil(image)), dtype=np.float32)
    if rgb.shape[:2] != class_map.shape:
        raise ValueError(f"class map of shape {class_map.shape} for an image of (H, W) {rgb.shape[:2]}")
    weight = np.where(class_map > 0, np.float32(alpha), np.float32(0))[..., None]
    colors = np.asarray(palette, dtype=np.float32)[class_map]
    return Image.fromarray(np.rint(rgb + weight * (colors - rgb)).astype(np.uint8))
