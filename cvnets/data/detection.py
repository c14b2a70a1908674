"""Datasets of the detection task: procedural shape scenes with boxes, and COCO or YOLO folders on disk.

An item is `(image, target)`: image float32 (C, H, W) in [0, 1] at the model's input size, target a dict
of `boxes` (N, 4) x1, y1, x2, y2 in input pixels, `labels` (N,) 0-based classes, `crowd` (N,) bool, and
`letterbox` (scale, pad_x, pad_y) with `orig_size` (H, W), which map boxes back to the image file. Images
on disk are letterboxed (aspect kept, grey padding) by the runtime's own function, so training,
evaluation and `predict.py` see an image the same way.
"""

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset

from cvnets.data.formats.boxes import BoxedImage, read_coco, read_yolo, write_coco
from cvnets.data.formats.images import in_split
from cvnets.data.procedural import ProceduralDataset, frame_size
from cvnets.data.synthetic.scenes import CLASS_NAMES, SceneConfig, scene_sample
from cvnets.errors import ConfigError, DataError
from cvnets.runtime.images import LETTERBOX_FILL, letterbox, read_image

SHAPE_CLASSES = list(CLASS_NAMES[1:])  # detection has no background class
LAYOUTS = ("coco", "yolo")
STRIDE = 32  # the detector's coarsest stride: frame sides are multiples of it
# image_size: auto (DetectionFolderDataset.resolve_auto): the sides tried, the box quantile, its least side
AUTO_SIZES = tuple(range(256, 641, 64))
AUTO_QUANTILE, AUTO_MIN_BOX = 0.2, 8.0


def collate(items: Sequence[tuple[torch.Tensor, dict]]) -> tuple[torch.Tensor, list[dict]]:
    """Images stacked into one batch; targets kept as a list (each image has its own number of boxes)."""
    return torch.stack([image for image, _ in items]), [target for _, target in items]


def _target(boxes, labels, crowd=None, params=(1.0, 0, 0), orig=(0, 0)) -> dict[str, torch.Tensor]:
    boxes = torch.as_tensor(np.asarray(boxes, np.float32).reshape(-1, 4))
    return {
        "boxes": boxes,
        "labels": torch.as_tensor(np.asarray(labels, np.int64).reshape(-1)),
        "crowd": torch.zeros(len(boxes), dtype=torch.bool) if crowd is None else torch.as_tensor(crowd),
        "letterbox": torch.tensor(params, dtype=torch.float32),
        "orig_size": torch.tensor(orig, dtype=torch.int64),
    }


def _check_classes(model_classes: Sequence[str] | None, data_classes: Sequence[str], where: str) -> list[str]:
    if model_classes is not None and list(model_classes) != list(data_classes):
        raise DataError(
            f"{where}: classes {list(data_classes)} differ from the model's {list(model_classes)}"
        )
    return list(data_classes)


def _short_sides(r: BoxedImage) -> np.ndarray:
    """Each box's shorter side over the photo's longer side (its size once letterboxed), crowd regions out."""
    short = np.minimum(r.boxes[:, 2] - r.boxes[:, 0], r.boxes[:, 3] - r.boxes[:, 1]) / max(r.height, r.width)
    return short[~r.crowd] if len(r.crowd) == len(short) else short


def _read_split(root: str, split: str, layout: str) -> tuple[list[BoxedImage], list[str], Path]:
    """The photos of a split: `root/<split>/` in the layout when it exists (a missing `test/` reads
    `val/`), else those of `root` whose names hash into the split."""
    if layout not in LAYOUTS:
        raise ConfigError(f"data.layout must be one of {LAYOUTS}, got {layout!r}")
    root_path = Path(root)
    if not root_path.is_dir():
        raise DataError(f"data.root {root!r} does not exist or is not a directory")
    folder, filtered = root_path / split, False
    if not folder.is_dir() and split == "test" and (root_path / "val").is_dir():
        folder = root_path / "val"
    elif not folder.is_dir():
        folder, filtered = root_path, split != "all"
    if layout == "coco":
        file = folder / "annotations.json"
        if not file.is_file():
            raise DataError(f"{folder}: no annotations.json (COCO layout: annotations.json + images/)")
        records, names = read_coco(file)
    else:
        records, names = read_yolo(folder)
    if filtered:
        records = [r for r in records if in_split(r.path.name, split)]
    if not records:
        raise DataError(f"{folder}: no images for split {split!r}")
    return records, names, folder


class ShapeBoxesDataset(ProceduralDataset):
    """Shape scenes with one box per visible object, tight around its occlusion-aware rendered mask;
    item i fixed by (seed, split, i). Objects cut by the border keep the visible part's box; objects
    hidden entirely have none; `scene.min_objects: 0` gives empty images."""

    settings, settings_key = SceneConfig, "scene"
    min_size = size_multiple = STRIDE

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
        self.class_names = _check_classes(class_names, SHAPE_CLASSES, "shape scenes")

    def sample(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(image HxWx3, boxes (N, 4), labels (N,)) of item i."""
        s = scene_sample(self.seed, self.split, i, self.cfg)
        boxes = np.array([o.box for o in s.objects], np.float32).reshape(-1, 4)
        return s.image, boxes, np.array([o.class_index - 1 for o in s.objects], np.int64)

    def __getitem__(self, i: int) -> tuple[torch.Tensor, dict]:
        image, boxes, labels = self.sample(i)
        h, w = self.image_size
        return torch.from_numpy(image).permute(2, 0, 1).contiguous(), _target(boxes, labels, orig=(h, w))

    collate_fn = staticmethod(collate)

    def write(self, root: Path, n: int) -> Path:
        """The first n items as a COCO folder (`images/`, `annotations.json`) that `data=coco` reads."""
        samples = [(f"{self.split}_{i:06d}", *self.sample(i)) for i in range(min(n, self.size))]
        write_coco(root, samples, self.class_names)
        return root


class DetectionFolderDataset(Dataset):
    """Photos with boxes on disk in COCO (`annotations.json` + `images/`) or YOLO (`images/` + `labels/`)
    layout, letterboxed to `image_size` (`auto`: chosen from the training boxes, `resolve_auto`). Splits:
    `root/<split>/` in that layout when it exists (a missing `test/` falls back to `val/`), else one
    folder split 80/10/10 by a stable hash of the file names.

    `repeat` (training only): passes over the photos per epoch, each augmented afresh, so a few hundred
    photos make an epoch long enough to validate once per epoch. `augment` (training only): box-aware
    flips, scale and translation jitter and colour jitter (torchvision transforms v2 on
    `tv_tensors.BoundingBoxes`; boxes are clipped, and dropped when they leave the picture). `mosaic`
    (training only): the share of training samples that are four photos tiled around a random point
    (YOLOv4's mosaic, Bochkovskiy et al. 2020), each letterboxed whole into its tile, so every box stays
    whole: more objects per image, at smaller scales, in other contexts; augmented like any sample.
    """

    def __init__(
        self,
        root: str,
        split: str = "train",
        layout: str = "coco",
        image_size: int | Sequence[int] | str = 256,
        channels: int = 3,
        augment: bool = False,
        repeat: int = 1,
        class_names: Sequence[str] | None = None,
        mosaic: float = 0.0,
    ) -> None:
        if not isinstance(repeat, int) or repeat < 1:
            raise ConfigError(f"data.repeat must be a positive integer, got {repeat!r}")
        if not 0 <= mosaic <= 1:
            raise ConfigError(f"data.mosaic is a share of the training samples in [0, 1], got {mosaic!r}")
        if channels not in (1, 3):
            raise ConfigError(f"data.channels must be 1 or 3, got {channels}")
        if image_size == "auto":
            auto = self.resolve_auto(root=root, layout=layout, repeat=repeat)
            image_size, repeat = auto["image_size"], auto["repeat"]
        self.records, names, folder = _read_split(root, split, layout)
        self.class_names = _check_classes(class_names, names, str(folder))
        self.channels, self.image_size = channels, frame_size(image_size, STRIDE, STRIDE)
        self.transform = _augmentation() if augment and split == "train" else None
        self.repeat = repeat if split == "train" else 1
        self.mosaic = mosaic if split == "train" else 0.0

    @classmethod
    def resolve_auto(cls, root: str, layout: str = "coco", repeat: int = 1, **_: Any) -> dict[str, Any]:
        """`image_size: auto`, chosen from the training photos' boxes: the smallest side from 256 up to 640
        (in steps of 64) at which a fifth of the boxes keep a shorter side of at least 8 px (the finest
        stride) once letterboxed; `repeat` counts passes at 256 px and shrinks with the size, so training
        costs what it would at 256. Small, crowded objects get the pixels they need; photos of large
        objects stay at 256 (docs/BENCHMARKS.md: photos of crowded small objects)."""
        records, _, folder = _read_split(root, "train", layout)
        sides, size = np.concatenate([_short_sides(r) for r in records]), AUTO_SIZES[0]
        if len(sides):
            small = float(np.quantile(sides, AUTO_QUANTILE))
            size = next((s for s in AUTO_SIZES if small * s >= AUTO_MIN_BOX), AUTO_SIZES[-1])
        passes = max(1, round(repeat * (AUTO_SIZES[0] / size) ** 2))
        why = f"data.image_size=auto: {size} px for the boxes of {folder}" + (
            f"; data.repeat {repeat} -> {passes} (the pixels of {repeat} passes at {AUTO_SIZES[0]} px)"
            if passes != repeat
            else ""
        )
        return {"image_size": size, "repeat": passes, "why": why}

    def __len__(self) -> int:
        return len(self.records) * self.repeat

    def _letterboxed(self, r: BoxedImage, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, tuple]:
        array, params = letterbox(read_image(r.path), self.channels, size)
        scale, pad_x, pad_y = params
        return array, r.boxes * scale + np.array([pad_x, pad_y, pad_x, pad_y], np.float32), params

    def __getitem__(self, i: int) -> tuple[torch.Tensor, dict]:
        r = self.records[i % len(self.records)]
        # torch's generator, like the augmentation: seeded per training step (SeedEveryStep) and per worker
        if self.mosaic and float(torch.rand(())) < self.mosaic:
            x, target = self._mosaic(r)
        else:
            array, boxes, params = self._letterboxed(r, self.image_size)
            x = torch.from_numpy(array)
            target = _target(boxes, r.labels, r.crowd, params, (r.height, r.width))
        if self.transform is not None:
            x, target = self.transform(x, target)
        return x, target

    def _mosaic(self, first: BoxedImage) -> tuple[torch.Tensor, dict]:
        """`first` and three random photos, tiled around a point in the middle half of the picture."""
        h, w = self.image_size
        cy, cx = (int(n * (0.25 + 0.5 * float(torch.rand(())))) for n in (h, w))
        picks = [first] + [self.records[k] for k in torch.randint(len(self.records), (3,)).tolist()]
        canvas = np.full((self.channels, h, w), LETTERBOX_FILL, np.float32)
        boxes, labels, crowd = [], [], []
        tiles = [(0, 0, cy, cx), (0, cx, cy, w), (cy, 0, h, cx), (cy, cx, h, w)]  # y0, x0, y1, x1
        for r, (y0, x0, y1, x1) in zip(picks, tiles, strict=True):
            canvas[:, y0:y1, x0:x1], tile_boxes, _ = self._letterboxed(r, (y1 - y0, x1 - x0))
            boxes.append(tile_boxes + np.array([x0, y0, x0, y0], np.float32))
            labels.append(r.labels)
            crowd.append(r.crowd)
        # a mosaic maps back to no single file: identity letterbox, the picture's own size
        return torch.from_numpy(canvas), _target(
            np.concatenate(boxes), np.concatenate(labels), np.concatenate(crowd), orig=(h, w)
        )

    collate_fn = staticmethod(collate)


def _augmentation() -> Any:
    from torchvision import tv_tensors
    from torchvision.transforms import v2

    ops = v2.Compose(
        [
            v2.RandomHorizontalFlip(),
            v2.RandomAffine(degrees=0, translate=(0.1, 0.1), scale=(0.6, 1.4), fill=114 / 255),
            v2.ColorJitter(brightness=0.3, contrast=0.3, saturation=0.3, hue=0.02),
            v2.ClampBoundingBoxes(),
            v2.SanitizeBoundingBoxes(min_size=2, labels_getter=lambda s: (s[1]["labels"], s[1]["crowd"])),
        ]
    )

    def apply(x: torch.Tensor, target: dict) -> tuple[torch.Tensor, dict]:
        boxes = tv_tensors.BoundingBoxes(target["boxes"], format="XYXY", canvas_size=tuple(x.shape[-2:]))
        sample = {"boxes": boxes, "labels": target["labels"], "crowd": target["crowd"]}
        x, out = ops(tv_tensors.Image(x), sample)
        target = dict(
            target, boxes=out["boxes"].as_subclass(torch.Tensor), labels=out["labels"], crowd=out["crowd"]
        )
        return x.as_subclass(torch.Tensor).clamp(0, 1), target

    return apply
