"""Detection: images letterboxed to the input size; the graph's own NMS gives `detections` (N, max_det, 6:
x1 y1 x2 y2 score class) and `num_detections` (N,), which are mapped back to each image's pixels."""

import colorsys
import json
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from PIL import Image, ImageDraw

from cvnets.errors import CvnetsError
from cvnets.runtime.images import letterbox, letterbox_params, to_rgb, unletterbox_boxes
from cvnets.runtime.metadata import PREFIX, ModelInfo

OUTPUTS = ("detections", "num_detections")


def check(info: ModelInfo) -> None:
    if info.props.get(PREFIX + "end_to_end") == "false":
        raise CvnetsError(
            f"{info.path}: exported with raw boxes and scores (module.export_nms=false), for your own NMS; "
            "the runtime and predict.py need the default end-to-end export"
        )


def prepare(image: Image.Image, info: ModelInfo) -> np.ndarray:
    """The image fitted into the input size, aspect kept, padded grey (as in training and evaluation)."""
    return letterbox(image, info.channels, info.input_size)[0]


def decode(
    outputs: Mapping[str, np.ndarray], info: ModelInfo, sizes: Sequence[tuple[int, int]]
) -> list[dict[str, Any]]:
    """Per image, its detections best first, in its own pixels: box [x1, y1, x2, y2], score, class."""
    dets, counts = outputs["detections"], outputs["num_detections"]
    if dets.ndim != 3 or dets.shape[2] != 6 or len(dets) != len(sizes):
        raise CvnetsError(
            f"{info.path}: output 'detections' has shape {dets.shape}, expected ({len(sizes)}, K, 6)"
        )
    results = []
    for d, k, (height, width) in zip(dets, counts.tolist(), sizes, strict=True):
        d = d[: int(k)]
        boxes = unletterbox_boxes(d[:, :4], letterbox_params(height, width, info.input_size), height, width)
        found = []
        for box, score, cls in zip(
            boxes.tolist(), d[:, 4].tolist(), d[:, 5].astype(int).tolist(), strict=True
        ):
            if not 0 <= cls < len(info.class_names):
                raise CvnetsError(
                    f"{info.path}: detection of class {cls}, but the metadata names {len(info.class_names)}"
                )
            found.append(
                {
                    "class": info.class_names[cls],
                    "class_index": cls,
                    "score": round(score, 4),
                    "box": [round(v, 2) for v in box],
                }
            )
        results.append({"detections": found})
    return results


def summarize(result: Mapping[str, Any]) -> str:
    """One line per detection: `class  score  x1 y1 x2 y2`; `no detections` when there are none."""
    lines = [
        f"{d['class']}\t{d['score']:.3f}\t" + " ".join(f"{v:.1f}" for v in d["box"])
        for d in result["detections"]
    ]
    return "\n".join(lines) or "no detections"


def render(result: Mapping[str, Any], image: Image.Image, info: ModelInfo) -> dict[str, Image.Image]:
    """`boxes`: the image with each detection's box, class and score drawn."""
    return {"boxes": draw_boxes(image, result["detections"], len(info.class_names))}


def class_colour(index: int, classes: int) -> tuple[int, int, int]:
    r, g, b = colorsys.hsv_to_rgb((index / max(classes, 1)) % 1.0, 0.85, 1.0)
    return int(r * 255), int(g * 255), int(b * 255)


def draw_boxes(image: Image.Image, detections: Sequence[Mapping[str, Any]], classes: int) -> Image.Image:
    """A copy of `image` (RGB) with boxes; a detection with a `score` is labelled `class score`."""
    out = to_rgb(image).copy()
    draw = ImageDraw.Draw(out)
    width = max(1, round(max(out.size) / 300))
    for d in detections:
        colour = class_colour(d["class_index"], classes)
        x1, y1, x2, y2 = d["box"]
        draw.rectangle([x1, y1, max(x1, x2 - 1), max(y1, y2 - 1)], outline=colour, width=width)
        label = f"{d['class']} {d['score']:.2f}" if "score" in d else str(d["class"])
        draw.text((x1 + 2, max(0, y1 - 11)), label, fill=colour)
    return out


def coco_results(
    predictions: Sequence[Mapping[str, Any]], annotations: Mapping[str, Any] | None, names
) -> list:
    """predict.py's records as COCO results (image_id, category_id, bbox [x, y, w, h], score).

    With a COCO annotation file, images are matched to its ids by file name and classes to its
    categories by name, so pycocotools scores the list against that file directly; without one, images
    are numbered from 1 in input order and categories are the class index + 1 (as make_dataset.py writes).
    """
    ids, categories = None, {n: i + 1 for i, n in enumerate(names)}
    if annotations is not None:
        ids = {}
        for im in annotations["images"]:
            ids.setdefault(im["file_name"].rsplit("/", 1)[-1], im["id"])
        categories = {c["name"]: c["id"] for c in annotations["categories"]}
    out = []
    for n, record in enumerate(predictions, 1):
        name = record["file"].replace("\\", "/").rsplit("/", 1)[-1]
        if ids is not None and name not in ids:
            raise CvnetsError(f"{record['file']}: no image named {name!r} in the annotations file")
        image_id = n if ids is None else ids[name]
        for d in record["detections"]:
            if d["class"] not in categories:
                raise CvnetsError(f"class {d['class']!r} is not a category of the annotations file")
            x1, y1, x2, y2 = d["box"]
            out.append(
                {
                    "image_id": image_id,
                    "category_id": categories[d["class"]],
                    "bbox": [x1, y1, round(x2 - x1, 2), round(y2 - y1, 2)],
                    "score": d["score"],
                }
            )
    return out


def read_annotations(path) -> dict:
    try:
        data = json.loads(open(path).read())  # noqa: SIM115
    except (OSError, json.JSONDecodeError) as e:
        raise CvnetsError(f"annotations {path}: not a readable COCO file ({e})") from e
    if not isinstance(data.get("images"), list) or not isinstance(data.get("categories"), list):
        raise CvnetsError(f"annotations {path}: a COCO file needs 'images' and 'categories' lists")
    return data
