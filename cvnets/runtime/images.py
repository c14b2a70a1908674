"""Finding and reading user images, and turning them into the float32 NCHW batches exported models take."""

import glob
import os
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


def to_array(image: Image.Image, channels: int, size: tuple[int, int] | None = None) -> np.ndarray:
    """`image` as a float32 (channels, H, W) array in [0, 1], resized bilinearly to `size` (H, W) if given."""
    image = _to_8bit(image).convert("L" if channels == 1 else "RGB")
    if size is not None and image.size != (size[1], size[0]):
        image = image.resize((size[1], size[0]), Image.Resampling.BILINEAR)
    array = np.asarray(image, dtype=np.float32) / 255.0
    return array[None] if channels == 1 else array.transpose(2, 0, 1)


def to_rgb(image: Image.Image) -> Image.Image:
    """`image` as 8-bit RGB, scaling 16-bit and float images as `to_array` does; alpha is dropped."""
    return _to_8bit(image).convert("RGB")


def rgb_frame(image: ImageLike) -> np.ndarray:
    """Any ImageLike as a uint8 (H, W, 3) RGB array (grey frames replicated, 16-bit ones scaled); a
    uint8 RGB array is returned as is, so video frames pass through without a copy."""
    if isinstance(image, np.ndarray) and image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3:
        return image
    return np.asarray(to_rgb(to_pil(image)))


def pad_to_multiple(array: np.ndarray, multiple: int) -> np.ndarray:
    """Pad a (C, H, W) array at the bottom and right so H and W become multiples of `multiple` (the
    array itself when they are).

    Edge replication, not zeros, so the padding does not look like a dark object to the model, and
    not reflection, which would mirror objects near the border and is undefined for 1-pixel images.
    """
    height, width = array.shape[1:]
    if not (height % multiple or width % multiple):
        return array  # already a multiple: no copy
    pad = ((0, 0), (0, -height % multiple), (0, -width % multiple))
    return np.pad(array, pad, mode="edge")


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


LETTERBOX_FILL = 114 / 255  # the grey YOLO pads with, so padding looks like no object in particular


def letterbox_params(height: int, width: int, size: tuple[int, int]) -> tuple[float, int, int]:
    """(scale, pad_x, pad_y) that fit an image of `height` x `width` into `size` (H, W), aspect kept, centred.

    A pixel at (x, y) of the image lands at (x * scale + pad_x, y * scale + pad_y) of the letterboxed one.
    """
    scale = min(size[0] / height, size[1] / width)
    new_h, new_w = max(1, round(height * scale)), max(1, round(width * scale))
    return scale, (size[1] - new_w) // 2, (size[0] - new_h) // 2


def letterbox(image: Image.Image, channels: int, size: tuple[int, int]) -> tuple[np.ndarray, tuple]:
    """`image` resized to fit `size` (H, W) with its aspect kept and padded with LETTERBOX_FILL.

    Returns the float32 (channels, H, W) array in [0, 1] and its `letterbox_params`.
    """
    scale, pad_x, pad_y = params = letterbox_params(image.height, image.width, size)
    new_w, new_h = max(1, round(image.width * scale)), max(1, round(image.height * scale))
    inner = to_array(image, channels, (new_h, new_w))
    out = np.full((channels, *size), LETTERBOX_FILL, np.float32)
    out[:, pad_y : pad_y + new_h, pad_x : pad_x + new_w] = inner
    return out, params


def unletterbox_boxes(
    boxes: np.ndarray, params: tuple[float, int, int], height: int, width: int
) -> np.ndarray:
    """(N, 4) x1, y1, x2, y2 boxes of the letterboxed input mapped back to the original image, clipped."""
    scale, pad_x, pad_y = params
    out = (np.asarray(boxes, np.float32) - np.array([pad_x, pad_y, pad_x, pad_y], np.float32)) / scale
    np.clip(out[:, 0::2], 0, width, out=out[:, 0::2])
    np.clip(out[:, 1::2], 0, height, out=out[:, 1::2])
    return out
