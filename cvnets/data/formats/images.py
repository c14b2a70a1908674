"""Image files: listing, splitting a flat folder, and reading any size or mode into a float array."""

import hashlib
from pathlib import Path

import numpy as np

from cvnets.errors import DataError
from cvnets.runtime.images import read_image, to_array

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")
SPLIT_FRACTIONS = {"train": (0.0, 0.8), "val": (0.8, 0.9), "test": (0.9, 1.0), "all": (0.0, 1.0)}


def list_images(folder: Path) -> list[Path]:
    """Image files directly inside `folder`, sorted by name."""
    return sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)


def in_split(relative_path: str, split: str) -> bool:
    """Whether a file of a flat folder belongs to a split: a stable hash of its path, 80/10/10."""
    if split not in SPLIT_FRACTIONS:
        raise DataError(f"split must be one of {sorted(SPLIT_FRACTIONS)}, got {split!r}")
    lo, hi = SPLIT_FRACTIONS[split]
    digest = hashlib.sha1(relative_path.encode()).digest()
    u = int.from_bytes(digest[:8], "big") / 2**64
    return lo <= u < hi


def split_root(root: Path, split: str) -> tuple[Path, bool]:
    """`root/<split>` when it exists (use it whole), else `root` filtered by `in_split`."""
    if not root.is_dir():
        raise DataError(f"data.root {str(root)!r} does not exist or is not a directory")
    sub = root / split
    return (sub, False) if sub.is_dir() else (root, split != "all")


def load_image(path: Path, channels: int, size: tuple[int, int] | None = None) -> np.ndarray:
    """Read an image as float32 (channels, H, W) in [0, 1], resized (bilinear) to `size` = (H, W).

    The runtime's own reader and conversion (16-bit and float images scaled, not clipped), so training,
    eval.py and predict.py turn a file into the same pixels; a bad file is a DataError naming it.
    """
    return to_array(read_image(path), channels, size)
