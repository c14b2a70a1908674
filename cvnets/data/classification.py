"""Datasets of the classification task: procedural digits and an ImageFolder on disk."""

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from PIL import Image
from torch.utils.data import Dataset

from cvnets.data.formats.images import in_split, list_images, split_root
from cvnets.data.synthetic.digits import CLASS_NAMES, Handwriting, digit_sample
from cvnets.errors import ConfigError, DataError
from cvnets.runtime.classification import frame_input
from cvnets.runtime.framing import FRAMINGS
from cvnets.runtime.images import read_image


def _check_classes(model_classes: Sequence[str] | None, data_classes: Sequence[str], where: str) -> list[str]:
    """The class list to use; every class of the data must be one the model knows."""
    if model_classes is None:
        return list(data_classes)
    unknown = [c for c in data_classes if c not in model_classes]
    if unknown:
        raise DataError(f"{where}: classes {unknown} are not among the model's classes {list(model_classes)}")
    return list(model_classes)


class DigitsDataset(Dataset):
    """Handwriting-like digits generated on the fly: item i of a split is fixed by (seed, split, i).

    `handwriting` sets the generator's sources of variety (cvnets.data.synthetic.digits.Handwriting).
    """

    channels = 1

    def __init__(
        self,
        size: int,
        split: str = "train",
        seed: int = 0,
        image_size: int = 28,
        class_names: Sequence[str] | None = None,
        handwriting: Mapping[str, Any] | None = None,
    ) -> None:
        if size < 1:
            raise ConfigError(f"digits dataset size must be >= 1, got {size}")
        unknown = sorted(set(handwriting or {}) - set(Handwriting.names()))
        if unknown:
            raise ConfigError(
                f"data.handwriting: unknown keys {unknown}; valid: {', '.join(Handwriting.names())}"
            )
        try:
            self.style = Handwriting(**(handwriting or {}))
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"data.handwriting: {exc}") from exc
        if image_size < 8:
            raise ConfigError(f"data.image_size must be >= 8 for digits, got {image_size}")
        self.size, self.split, self.seed = size, split, seed
        self.image_size = (image_size, image_size)
        self.class_names = _check_classes(class_names, CLASS_NAMES, "digits dataset")
        self._index = [self.class_names.index(c) for c in CLASS_NAMES]

    def __len__(self) -> int:
        return self.size

    def __getitem__(self, i: int) -> tuple[torch.Tensor, int]:
        image, label = digit_sample(self.seed, self.split, i, self.image_size[0], self.style)
        return torch.from_numpy(image)[None], self._index[label]

    def write(self, root: Path, n: int) -> Path:
        """Write the first n samples as the ImageFolder that ImageFolderDataset reads (root/<class>/*.png)."""
        for i in range(min(n, self.size)):
            image, label = digit_sample(self.seed, self.split, i, self.image_size[0], self.style)
            folder = root / CLASS_NAMES[label]
            folder.mkdir(parents=True, exist_ok=True)
            Image.fromarray((image * 255).round().astype(np.uint8)).save(folder / f"{self.split}_{i:06d}.png")
        return root


class ImageFolderDataset(Dataset):
    """`root/<class name>/*.png|jpg` (any size, gray or RGB), resized to `image_size`, or, with `framing`
    digit, framed like MNIST at each image's own resolution (cvnets.runtime.framing), as predict.py frames
    it for a digit model: eval.py sets `framing` from the model it scores.

    With `root/train`, `root/val`, `root/test` present each split reads its own folder; otherwise a
    stable hash of each file's path assigns it to train/val/test (80/10/10), and split "all" reads everything.
    """

    def __init__(
        self,
        root: str,
        split: str = "train",
        image_size: int = 28,
        channels: int = 1,
        class_names: Sequence[str] | None = None,
        framing: str = "resize",
    ) -> None:
        if channels not in (1, 3):
            raise ConfigError(f"data.channels must be 1 or 3, got {channels}")
        if framing not in FRAMINGS:
            raise ConfigError(
                f"data.reader_options.framing (folder.options.framing) must be one of {', '.join(FRAMINGS)}; "
                f"got {framing!r}"
            )
        if framing == "digit" and channels != 1:
            raise ConfigError("folder.options.framing=digit needs single-channel input (data.channels=1)")
        folder, filtered = split_root(Path(root), split)
        class_dirs = sorted(p for p in folder.iterdir() if p.is_dir() and not p.name.startswith("."))
        if not class_dirs:
            raise DataError(f"{folder}: no class folders found (expected {folder}/<class name>/*.png)")
        self.class_names = _check_classes(class_names, [p.name for p in class_dirs], str(folder))
        self.samples: list[tuple[Path, int]] = []
        for d in class_dirs:
            label = self.class_names.index(d.name)
            for f in list_images(d):
                if not filtered or in_split(f"{d.name}/{f.name}", split):
                    self.samples.append((f, label))
        if not self.samples:
            raise DataError(
                f"{folder}: no images for split {split!r} (suffixes .png .jpg .jpeg .bmp .tif .webp)"
            )
        self.channels = channels
        self.image_size = (image_size, image_size)
        self.framing = framing

    def __len__(self) -> int:
        return len(self.samples)

    def __getitem__(self, i: int) -> tuple[torch.Tensor, int]:
        path, label = self.samples[i]
        image = frame_input(read_image(path), self.framing, self.channels, self.image_size)
        return torch.from_numpy(image), label
