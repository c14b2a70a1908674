"""Box annotations on disk: COCO (`annotations.json` + `images/`) and YOLO txt (`images/` + `labels/`).

Both readers give the same thing, a list of `BoxedImage` (file, size, boxes in pixels as x1, y1, x2, y2,
0-based class indices) and the class names, after checking every entry: a box outside its image (more
than half a pixel), a negative size, an unknown category or image id, a missing image file is a DataError
that names the file and the entry. Degenerate boxes (zero width or height) are dropped, as COCO's own
tools drop them. Crowd regions (`iscrowd: 1`) are kept, flagged, and neither trained on nor missed by the
metric (pycocotools' rule).
"""

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image

from cvnets.data.formats.images import IMAGE_SUFFIXES, list_images
from cvnets.errors import DataError

TOLERANCE = 0.5  # px a box may pass its image's border (rounding in converted annotations)


@dataclass
class BoxedImage:
    path: Path
    height: int
    width: int
    boxes: np.ndarray  # float32 (N, 4) x1, y1, x2, y2 in pixels of the image file
    labels: np.ndarray  # int64 (N,) 0-based class index
    crowd: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))  # (N,) COCO iscrowd
    image_id: int = 0


def _image_size(path: Path, where: str) -> tuple[int, int]:
    if not path.is_file():
        raise DataError(f"{where}: image file {path} does not exist")
    try:
        with Image.open(path) as im:
            return im.height, im.width
    except OSError as e:
        raise DataError(f"{where}: {path} is not a readable image ({e})") from e


def _checked_box(x1: float, y1: float, x2: float, y2: float, h: int, w: int, where: str) -> np.ndarray:
    if x2 < x1 or y2 < y1:
        raise DataError(f"{where}: box has a negative size (x1, y1, x2, y2 = {x1:g}, {y1:g}, {x2:g}, {y2:g})")
    if x1 < -TOLERANCE or y1 < -TOLERANCE or x2 > w + TOLERANCE or y2 > h + TOLERANCE:
        raise DataError(
            f"{where}: box (x1, y1, x2, y2 = {x1:g}, {y1:g}, {x2:g}, {y2:g}) lies outside its {w}x{h} image"
        )
    return np.clip(np.array([x1, y1, x2, y2], np.float32), 0, [w, h, w, h])


def read_coco(annotations: Path, images_dir: Path | None = None) -> tuple[list[BoxedImage], list[str]]:
    """A COCO detection file: images (id, file_name, width, height), annotations (image_id, category_id,
    bbox [x, y, w, h], iscrowd), categories (id, name). Classes are the categories in id order; image
    files are looked up in `images_dir` (default: `images/` beside the file, else beside the file)."""
    try:
        data = json.loads(annotations.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise DataError(f"{annotations}: not a readable COCO annotation file ({e})") from e
    for key in ("images", "annotations", "categories"):
        if not isinstance(data.get(key), list):
            raise DataError(
                f"{annotations}: no '{key}' list (a COCO file has images, annotations, categories)"
            )
    categories = sorted(data["categories"], key=lambda c: c["id"])
    index = {c["id"]: i for i, c in enumerate(categories)}
    names = [str(c["name"]) for c in categories]
    base = images_dir or (annotations.parent / "images")
    if not base.is_dir():
        base = annotations.parent
    images: dict[int, BoxedImage] = {}
    for entry in data["images"]:
        where = f"{annotations}: image id {entry.get('id')!r} ({entry.get('file_name')!r})"
        path = base / str(entry["file_name"])
        h, w = _image_size(path, where)
        if (entry.get("height", h), entry.get("width", w)) != (h, w):
            raise DataError(f"{where}: says {entry['width']}x{entry['height']}, the file is {w}x{h}")
        empty = np.zeros((0, 4), np.float32)
        images[entry["id"]] = BoxedImage(
            path, h, w, empty, np.zeros(0, np.int64), np.zeros(0, bool), entry["id"]
        )
    rows: dict[int, list[tuple[np.ndarray, int, bool]]] = {i: [] for i in images}
    for n, ann in enumerate(data["annotations"]):
        where = f"{annotations}: annotation {n} (id {ann.get('id')!r})"
        if ann.get("image_id") not in images:
            raise DataError(f"{where}: unknown image_id {ann.get('image_id')!r}")
        if ann.get("category_id") not in index:
            raise DataError(
                f"{where}: unknown category_id {ann.get('category_id')!r}; known: {sorted(index)}"
            )
        bbox = ann.get("bbox")
        if not (isinstance(bbox, list) and len(bbox) == 4 and all(isinstance(v, int | float) for v in bbox)):
            raise DataError(f"{where}: bbox must be [x, y, w, h], got {bbox!r}")
        x, y, bw, bh = (float(v) for v in bbox)
        im = images[ann["image_id"]]
        box = _checked_box(x, y, x + bw, y + bh, im.height, im.width, where)
        if bw > 0 and bh > 0:
            rows[ann["image_id"]].append((box, index[ann["category_id"]], bool(ann.get("iscrowd", 0))))
    for image_id, found in rows.items():
        if found:
            im = images[image_id]
            im.boxes = np.stack([b for b, _, _ in found])
            im.labels = np.array([c for _, c, _ in found], np.int64)
            im.crowd = np.array([z for _, _, z in found], bool)
    return list(images.values()), names


def read_yolo(folder: Path) -> tuple[list[BoxedImage], list[str]]:
    """`folder/images/*` with `folder/labels/<stem>.txt` (`class cx cy w h`, normalized; no file or an
    empty one: no boxes). Class names from `data.yaml` (`names:`) or `classes.txt`, here or one level up."""
    names = _yolo_names(folder)
    images_dir, labels_dir = folder / "images", folder / "labels"
    if not images_dir.is_dir():
        raise DataError(f"{folder}: no images/ folder (YOLO layout: images/ and labels/)")
    out = []
    for n, path in enumerate(list_images(images_dir)):
        h, w = _image_size(path, str(path))
        label = labels_dir / f"{path.stem}.txt"
        boxes, labels = [], []
        lines = label.read_text().splitlines() if label.is_file() else []
        for line_no, line in enumerate(lines, 1):
            if not line.strip():
                continue
            where = f"{label}:{line_no}"
            parts = line.split()
            try:
                cls, cx, cy, bw, bh = int(parts[0]), *(float(v) for v in parts[1:5])
                if len(parts) != 5:
                    raise ValueError
            except (ValueError, IndexError) as e:
                raise DataError(f"{where}: expected 'class cx cy w h', got {line.strip()!r}") from e
            if not 0 <= cls < len(names):
                raise DataError(f"{where}: unknown class {cls}; there are {len(names)} ({', '.join(names)})")
            box = _checked_box(
                (cx - bw / 2) * w, (cy - bh / 2) * h, (cx + bw / 2) * w, (cy + bh / 2) * h, h, w, where
            )
            if bw > 0 and bh > 0:
                boxes.append(box)
                labels.append(cls)
        out.append(
            BoxedImage(
                path,
                h,
                w,
                np.stack(boxes) if boxes else np.zeros((0, 4), np.float32),
                np.array(labels, np.int64),
                np.zeros(len(labels), bool),
                n + 1,
            )
        )
    return out, names


def _yolo_names(folder: Path) -> list[str]:
    for place in (folder, folder.parent):
        if (place / "data.yaml").is_file():
            from omegaconf import OmegaConf

            names = OmegaConf.to_container(OmegaConf.load(place / "data.yaml")).get("names")
            if isinstance(names, dict):
                names = [names[k] for k in sorted(names)]
            if not isinstance(names, list) or not names:
                raise DataError(f"{place / 'data.yaml'}: 'names' must list the class names")
            return [str(n) for n in names]
        if (place / "classes.txt").is_file():
            return [s.strip() for s in (place / "classes.txt").read_text().splitlines() if s.strip()]
    raise DataError(f"{folder}: no data.yaml (names: [...]) or classes.txt naming the YOLO classes")


def write_coco(
    root: Path, samples: list[tuple[str, np.ndarray, np.ndarray, np.ndarray]], names: list[str]
) -> Path:
    """Write `root/images/<stem>.png` and `root/annotations.json` from (stem, HxWx3 image in [0, 1],
    boxes (N, 4) x1 y1 x2 y2, labels (N,) 0-based); category ids are 1-based in class order."""
    (root / "images").mkdir(parents=True, exist_ok=True)
    images, annotations = [], []
    for image_id, (stem, image, boxes, labels) in enumerate(samples, 1):
        pixels = (np.clip(image, 0, 1) * 255).round().astype(np.uint8)
        Image.fromarray(pixels).save(root / "images" / f"{stem}.png")
        images.append(
            {"id": image_id, "file_name": f"{stem}.png", "height": image.shape[0], "width": image.shape[1]}
        )
        for (x1, y1, x2, y2), c in zip(boxes.tolist(), labels.tolist(), strict=True):
            w, h = x2 - x1, y2 - y1
            annotations.append(
                {
                    "id": len(annotations) + 1,
                    "image_id": image_id,
                    "category_id": int(c) + 1,
                    "bbox": [x1, y1, w, h],
                    "area": w * h,
                    "iscrowd": 0,
                }
            )
    categories = [{"id": i + 1, "name": n} for i, n in enumerate(names)]
    path = root / "annotations.json"
    path.write_text(json.dumps({"images": images, "annotations": annotations, "categories": categories}))
    return path


def yolo_labels(boxes: np.ndarray, labels: np.ndarray, height: int, width: int) -> str:
    """A YOLO label file's text: one `class cx cy w h` line per box (x1, y1, x2, y2 pixels), normalized."""
    return "".join(
        f"{c} {(x1 + x2) / 2 / width:.6f} {(y1 + y2) / 2 / height:.6f} "
        f"{(x2 - x1) / width:.6f} {(y2 - y1) / height:.6f}\n"
        for (x1, y1, x2, y2), c in zip(boxes.tolist(), labels.tolist(), strict=True)
    )


def write_yolo(
    root: Path, samples: list[tuple[str, np.ndarray, np.ndarray, np.ndarray]], names: list[str]
) -> Path:
    """The same samples in YOLO layout: `root/images/<stem>.png`, `root/labels/<stem>.txt`, `data.yaml`."""
    (root / "images").mkdir(parents=True, exist_ok=True)
    (root / "labels").mkdir(parents=True, exist_ok=True)
    for stem, image, boxes, labels in samples:
        h, w = image.shape[:2]
        Image.fromarray((np.clip(image, 0, 1) * 255).round().astype(np.uint8)).save(
            root / "images" / f"{stem}.png"
        )
        (root / "labels" / f"{stem}.txt").write_text(yolo_labels(boxes, labels, h, w))
    (root / "data.yaml").write_text("names: [" + ", ".join(names) + "]\n")
    return root


__all__ = [
    "IMAGE_SUFFIXES",
    "BoxedImage",
    "read_coco",
    "read_yolo",
    "write_coco",
    "write_yolo",
    "yolo_labels",
]
