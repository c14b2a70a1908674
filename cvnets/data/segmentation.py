"""Datasets of the segmentation task: procedural shape scenes and image/mask folders on disk."""

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from PIL import Image
from torch.utils.data import Dataset

from cvnets.data.formats.images import IMAGE_SUFFIXES, in_split, load_image, split_root
from cvnets.data.procedural import ProceduralDataset, frame_size
from cvnets.data.synthetic.scenes import CLASS_NAMES, SceneConfig, scene_sample
from cvnets.errors import ConfigError, DataError

IGNORE_INDEX = 255  # mask value that no loss or metric counts


def _check_classes(model_classes: Sequence[str] | None, data_classes: Sequence[str], where: str) -> list[str]:
    if model_classes is not None and list(model_classes[: len(data_classes)]) != list(data_classes):
        raise DataError(
            f"{where}: classes {list(data_classes)} differ from the model's {list(model_classes)}"
        )
    return list(model_classes or data_classes)


def write_pair(root: Path, stem: str, image: np.ndarray, mask: np.ndarray) -> None:
    """One sample in the on-disk layout: images/<stem>.png (RGB) and masks/<stem>.png (class indices)."""
    (root / "images").mkdir(parents=True, exist_ok=True)
    (root / "masks").mkdir(parents=True, exist_ok=True)
    pixels = (np.clip(image, 0, 1) * 255).round().astype(np.uint8)
    Image.fromarray(pixels).save(root / "images" / f"{stem}.png")
    Image.fromarray(mask.astype(np.uint8), mode="L").save(root / "masks" / f"{stem}.png")


class ShapeScenesDataset(ProceduralDataset):
    """Textured scenes of circles, triangles, rectangles, stars, crosses; item i fixed by (seed, split, i)."""

    settings, settings_key = SceneConfig, "scene"

    def __init__(
        self,
        size: int,
        split: str = "train",
        seed: int = 0,
        image_size: int | Sequence[int] = 128,
        scene: dict | None = None,
        class_names: Sequence[str] | None = None,
    ) -> None:
        super().__init__(size, split, seed, image_size, scene)
        self.class_names = _check_classes(class_names, CLASS_NAMES, "shape scenes")

    def sample(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        s = scene_sample(self.seed, self.split, i, self.cfg)
        return s.image, s.class_map

    def __getitem__(self, i: int) -> tuple[torch.Tensor, torch.Tensor]:
        image, mask = self.sample(i)
        return torch.from_numpy(image).permute(2, 0, 1).contiguous(), torch.from_numpy(mask.astype(np.int64))

    def write(self, root: Path, n: int) -> Path:
        """Write the first n samples in the folder layout SegmentationFolderDataset reads."""
        for i in range(min(n, self.size)):
            write_pair(root, f"{self.split}_{i:06d}", *self.sample(i))
        (root / "classes.txt").write_text("\n".join(self.class_names) + "\n")
        return root


class SegmentationFolderDataset(Dataset):
    """`root/images/<stem>.png|jpg` with `root/masks/<stem>.png` (uint8 class per pixel, 255 = ignore).

    Any image size: images are resized (bilinear) and masks (nearest) to `image_size`. Class names come
    from `root/classes.txt` (one per line) when present. Splits as for ImageFolder: `root/<split>/`
    when it exists, else a stable 80/10/10 hash split of the stems; "all" reads everything.
    """

    def __init__(
        self,
        root: str,
        split: str = "train",
        image_size: int | Sequence[int] = 128,
        channels: int = 3,
        class_names: Sequence[str] | None = None,
    ) -> None:
        if channels not in (1, 3):
            raise ConfigError(f"data.channels must be 1 or 3, got {channels}")
        folder, filtered = split_root(Path(root), split)
        images_dir, masks_dir = folder / "images", folder / "masks"
        for d in (images_dir, masks_dir):
            if not d.is_dir():
                raise DataError(f"{d} does not exist (expected {folder}/images/ and {folder}/masks/)")
        classes_file = folder / "classes.txt"
        if not classes_file.is_file():
            classes_file = Path(root) / "classes.txt"
        if classes_file.is_file():
            names = [line.strip() for line in classes_file.read_text().splitlines() if line.strip()]
            self.class_names = _check_classes(class_names, names, str(classes_file))
        elif class_names is not None:
            self.class_names = list(class_names)
        else:
            raise DataError(f"{folder}: no classes.txt; write one class name per line (index 0 first)")
        self.samples: list[tuple[Path, Path]] = []
        for image in sorted(p for p in images_dir.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES):
            if filtered and not in_split(image.stem, split):
                continue
            mask = masks_dir / f"{image.stem}.png"
            if not mask.is_file():
                raise DataError(f"{image}: no mask {mask}")
            self.samples.append((image, mask))
        if not self.samples:
            raise DataError(f"{images_dir}: no images for split {split!r}")
        self.channels = channels
        self.image_size = frame_size(image_size)

    def __len__(self) -> int:
        return len(self.samples)

    def __getitem__(self, i: int) -> tuple[torch.Tensor, torch.Tensor]:
        image_path, mask_path = self.samples[i]
        with Image.open(image_path) as im:
            native = (im.height, im.width)
        image = load_image(image_path, self.channels, self.image_size)
        try:
            with Image.open(mask_path) as m:
                if (m.height, m.width) != native:
                    size = f"{m.width}x{m.height}, its image {native[1]}x{native[0]}"
                    raise DataError(f"{mask_path}: mask is {size}")
                mask = np.asarray(m.convert("L").resize(self.image_size[::-1], Image.NEAREST))
        except OSError as e:
            raise DataError(f"{mask_path}: not a readable mask ({e})") from e
        bad = np.unique(mask[(mask >= len(self.class_names)) & (mask != IGNORE_INDEX)])
        if bad.size:
            raise DataError(
                f"{mask_path}: class indices {bad.tolist()} but there are {len(self.class_names)} classes "
                f"(0..{len(self.class_names) - 1}; {IGNORE_INDEX} = ignore)"
            )
        return torch.from_numpy(image), torch.from_numpy(mask.astype(np.int64))
