"""Finding and reading user images, and turning them into the float32 NCHW batches exported models take."""

import glob
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PIL import Image, UnidentifiedImageError

from cvnets.errors import CvnetsError, DataError

ImageLike = Image.Image | np.ndarray | str | os.PathLike
"""A PIL image, an HxW / HxWxC (C in 1, 3, 4) uint8, uint16 or [0, 1] float array, or an image file path."""


def expand_inputs(spec: str | os.PathLike) -> list[Path]:
    """The files `spec` names: a file, every file in a folder (sorted, not recursive) or a glob's matches.

    Files are not filtered by extension, so unreadable ones get reported rather than silently skipped;
    hidden files are left out, as a glob's `*` leaves them out.
    """
    text = os.path.expanduser(os.fspath(spec))
    path = Path(text)
    if path.is_file():
        return [path]
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.is_file() and not p.name.startswith("."))
        if not files:
            raise CvnetsError(f"input folder {path} contains no files")
        return files
    if any(char in text for char in "*?["):
        files = sorted(Path(p) for p in glob.glob(text, recursive=True) if os.path.isfile(p))
        if not files:
            raise CvnetsError(f"input pattern {text!r} matches no files")
        return files
    raise CvnetsError(f"input {text}: no such file or folder")


def read_image(path: str | os.PathLike) -> Image.Image:
    """Decode the image at `path` fully, so corrupt data fails here, naming the file, and not mid-batch.

    Like training's reader, it ignores EXIF orientation, so a model sees pixels as it saw them in training.
    """
    path = Path(path)
    try:
        with Image.open(path) as opened:
            opened.load()
            return opened.copy()
    except FileNotFoundError as exc:
        raise DataError(f"{path}: no such file") from exc
    except UnidentifiedImageError as exc:
        raise DataError(f"{path}: not a readable image (unknown format or corrupt data)") from exc
    except Exception as exc:  # Pillow's decoders raise many types (OSError, SyntaxError, ...) on bad data.
        raise DataError(f"{path}: not a readable image ({type(exc).__name__}: {exc})") from exc


def to_pil(image: ImageLike) -> Image.Image:
    """Any ImageLike as a PIL image; paths are read with `read_image`."""
    if isinstance(image, Image.Image):
        return image
    if isinstance(image, np.ndarray):
        return _array_to_image(image)
    return read_image(image)


def to_batch(images: Sequence[Image.Image], size: tuple[int, int], channels: int) -> np.ndarray:
    """Stack images as a float32 (N, channels, H, W) batch in [0, 1], each resized bilinearly to `size`."""
    height, width = size
    arrays = []
    for image in images:
        image = _to_8bit(image).convert("L" if channels == 1 else "RGB")
        if image.size != (width, height):
            image = image.resize((width, height), Image.Resampling.BILINEAR)
        array = np.asarray(image, dtype=np.float32) / 255.0
        arrays.append(array[None] if channels == 1 else array.transpose(2, 0, 1))
    if not arrays:
        return np.zeros((0, channels, height, width), dtype=np.float32)
    return np.stack(arrays)


def _to_8bit(image: Image.Image) -> Image.Image:
    """Map 16/32-bit integer images (as 16-bit range, like training's reader) and float ones ([0, 1]) to L.

    Pillow's own conversion clips these to 0..255 instead of scaling them.
    """
    if image.mode == "F":
        scale = 255.0
    elif image.mode.startswith("I"):
        scale = 1 / 257  # 65535 -> 255
    else:
        return image
    array = np.clip(np.asarray(image, dtype=np.float32) * scale, 0, 255)
    return Image.fromarray(array.astype(np.uint8))


def _array_to_image(array: np.ndarray) -> Image.Image:
    if array.ndim == 3 and array.shape[2] == 1:
        array = array[:, :, 0]
    if not (array.ndim == 2 or (array.ndim == 3 and array.shape[2] in (3, 4))):
        raise ValueError(f"image arrays must be HxW, HxWx1, HxWx3 or HxWx4; got shape {array.shape}")
    if np.issubdtype(array.dtype, np.floating):
        array = np.rint(np.clip(array, 0.0, 1.0) * 255)
    elif array.dtype == np.uint16:
        array = array / 257.0  # truncated below, as for 16-bit image files
    elif array.dtype != np.uint8:
        raise ValueError(f"image arrays must be uint8, uint16 or float in [0, 1]; got {array.dtype}")
    return Image.fromarray(array.astype(np.uint8))
