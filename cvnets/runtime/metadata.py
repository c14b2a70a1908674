"""The `cvnets.*` metadata an exported ONNX file carries, parsed into a typed, validated object."""

import dataclasses
import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cvnets.errors import CvnetsError
from cvnets.runtime.framing import FRAMINGS

PREFIX = "cvnets."


@dataclass(frozen=True)
class ModelInfo:
    """What a runtime needs to know about a model besides its graph."""

    path: Path
    task: str
    class_names: tuple[str, ...]
    input_size: tuple[int, int]  # (H, W)
    channels: int
    version: str
    size_multiple: int | None = None
    palette: tuple[tuple[int, int, int], ...] | None = None
    framing: str = "resize"  # classification: how an image becomes the input (resize, or digit: MNIST's)
    props: Mapping[str, str] = dataclasses.field(default_factory=dict)  # all metadata, for a task's own keys


def parse_metadata(path: Path, props: Mapping[str, str]) -> ModelInfo:
    """Validate `props` (an ONNX file's metadata_props) and build its ModelInfo.

    Every problem is a CvnetsError naming the file and the key, because a bad file is the user's to fix.
    """
    if f"{PREFIX}task" not in props:
        raise CvnetsError(f"{path}: not a cvnets model (no '{PREFIX}task' metadata); export it with cvnets")

    def field(key: str, required: bool = True) -> Any:
        raw = props.get(PREFIX + key)
        if raw is None:
            if required:
                raise CvnetsError(f"{path}: metadata '{PREFIX}{key}' is missing")
            return None
        if key in ("task", "version", "framing"):
            return raw
        try:
            return json.loads(raw)
        except json.JSONDecodeError as exc:
            raise CvnetsError(f"{path}: metadata '{PREFIX}{key}' is not valid JSON: {raw!r}") from exc

    def invalid(key: str, expected: str) -> CvnetsError:
        got = props[PREFIX + key]
        return CvnetsError(f"{path}: metadata '{PREFIX}{key}' must be {expected}, got {got!r}")

    class_names = field("class_names")
    if not isinstance(class_names, list) or not all(isinstance(name, str) for name in class_names):
        raise invalid("class_names", "a JSON list of strings")

    input_size = field("input_size")
    if not isinstance(input_size, list) or len(input_size) != 2 or not all(map(_is_positive_int, input_size)):
        raise invalid("input_size", "a JSON list [H, W] of positive integers")

    channels = field("input_channels")
    if not _is_positive_int(channels) or channels not in (1, 3):
        raise invalid("input_channels", "1 or 3")

    size_multiple = field("size_multiple", required=False)
    if size_multiple is not None and not _is_positive_int(size_multiple):
        raise invalid("size_multiple", "a positive integer")

    palette = field("palette", required=False)
    if palette is not None:
        if not isinstance(palette, list) or not all(_is_rgb(color) for color in palette):
            raise invalid("palette", "a JSON list of [r, g, b] colors with components in 0..255")
        palette = tuple(tuple(color) for color in palette)

    framing = field("framing", required=False) or "resize"
    if framing not in FRAMINGS:
        raise invalid("framing", " or ".join(repr(f) for f in FRAMINGS))

    return ModelInfo(
        path=path,
        task=field("task"),
        class_names=tuple(class_names),
        input_size=(input_size[0], input_size[1]),
        channels=channels,
        version=field("version"),
        size_multiple=size_multiple,
        palette=palette,
        framing=framing,
        props=dict(props),
    )


def _is_positive_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value > 0


def _is_rgb(color: object) -> bool:
    return (
        isinstance(color, list)
        and len(color) == 3
        and all(isinstance(c, int) and not isinstance(c, bool) and 0 <= c <= 255 for c in color)
    )
