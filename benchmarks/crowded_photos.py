"""Crowded small objects in real pixels, in COCO layout: the raccoons of the development photos, cut out
by their boxes (soft-edged ellipses) and pasted small, many to an image, onto real photos.

    .venv/bin/python -m benchmarks.crowded_photos OUT_DIR [small|medium]

OUT_DIR/train (300 images from the 160 training photos' raccoons) and OUT_DIR/val (60 from the 40
validation photos' raccoons), 640x480. `medium`: 6-25 raccoons per image, 3.5-10% of its width; `small`:
15-59, 1.2-3.5%. Backgrounds are crops of scikit-image's sample photos (coffee, cat, astronaut,
rocket, Hubble field, textures, camera, moon, text; in the `bench` extra). A stand-in for the photos of
crowded small objects the detection issue is judged on, which are not shown here: it measures what
`data.image_size` buys (docs/BENCHMARKS.md), it does not train the default models.
"""

import json
import sys
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFilter

RACCOON = Path(__file__).resolve().parents[2] / "shared" / "data" / "detection" / "raccoon"
# per size: object width as a share of the image width, objects per image [low, high), least height (px)
SETTINGS = {"medium": ((0.035, 0.10), (6, 26), 8), "small": ((0.012, 0.035), (15, 60), 6)}
WIDTH, HEIGHT = 640, 480


def _backgrounds() -> list[np.ndarray]:
    import skimage.data as sd

    # the coffee cup twice: the list the measured sets (docs/BENCHMARKS.md) were drawn from
    rgb = [sd.coffee(), sd.chelsea(), sd.astronaut(), sd.rocket(), sd.hubble_deep_field(), sd.coffee()]
    gray = [sd.grass(), sd.gravel(), sd.brick(), sd.camera(), sd.moon(), sd.text(), sd.page()]
    return rgb + [np.stack([g] * 3, -1) for g in gray]


def _cutouts(split: str) -> list[Image.Image]:
    ann = json.loads((RACCOON / split / "annotations.json").read_text())
    files = {im["id"]: im["file_name"] for im in ann["images"]}
    out = []
    for a in ann["annotations"]:
        x, y, w, h = a["bbox"]
        photo = Image.open(RACCOON / split / "images" / files[a["image_id"]]).convert("RGB")
        out.append(photo.crop((int(x), int(y), int(x + w), int(y + h))))
    return out


def write(root: Path, split: str, n: int, size: str, seed: int) -> None:
    (low, high), (fewest, most), least = SETTINGS[size]
    rng = np.random.default_rng(seed)
    cutouts, backgrounds = _cutouts(split), _backgrounds()
    (root / split / "images").mkdir(parents=True, exist_ok=True)
    images, anns = [], []
    for k in range(n):
        bg = backgrounds[rng.integers(len(backgrounds))]
        bh, bw = bg.shape[:2]
        s = rng.uniform(0.5, 1.0)
        cw, ch = max(64, int(bw * s)), max(48, int(bh * s))
        x0, y0 = rng.integers(0, bw - cw + 1), rng.integers(0, bh - ch + 1)
        canvas = Image.fromarray(bg[y0 : y0 + ch, x0 : x0 + cw]).resize((WIDTH, HEIGHT))
        placed: list[tuple[int, int, int, int]] = []
        for _ in range(int(rng.integers(fewest, most))):
            obj = cutouts[rng.integers(len(cutouts))]
            ow = int(WIDTH * rng.uniform(low, high))
            oh = max(least, int(ow * obj.height / obj.width * rng.uniform(0.85, 1.15)))
            obj = (obj.transpose(Image.FLIP_LEFT_RIGHT) if rng.random() < 0.5 else obj).resize((ow, oh))
            for _ in range(20):  # a free spot: objects do not overlap
                px, py = int(rng.integers(0, WIDTH - ow)), int(rng.integers(0, HEIGHT - oh))
                if all(
                    px >= q[0] + q[2] or q[0] >= px + ow or py >= q[1] + q[3] or q[1] >= py + oh
                    for q in placed
                ):
                    break
            else:
                continue
            mask = Image.new("L", (ow, oh), 0)
            ImageDraw.Draw(mask).ellipse((0, 0, ow - 1, oh - 1), fill=255)
            canvas.paste(obj, (px, py), mask.filter(ImageFilter.GaussianBlur(max(1, ow / 20))))
            placed.append((px, py, ow, oh))
        name = f"{split}_{k:04d}.jpg"
        canvas.save(root / split / "images" / name, quality=90)
        images.append({"id": k + 1, "file_name": name, "width": WIDTH, "height": HEIGHT})
        for box in placed:
            anns.append(
                {
                    "id": len(anns) + 1,
                    "image_id": k + 1,
                    "category_id": 1,
                    "bbox": [float(v) for v in box],
                    "area": float(box[2] * box[3]),
                    "iscrowd": 0,
                }
            )
    categories = [{"id": 1, "name": "raccoon"}]
    (root / split / "annotations.json").write_text(
        json.dumps({"images": images, "annotations": anns, "categories": categories})
    )
    print(f"{root / split}: {len(images)} images, {len(anns)} boxes")


def main() -> None:
    if len(sys.argv) not in (2, 3) or (len(sys.argv) == 3 and sys.argv[2] not in SETTINGS):
        raise SystemExit(__doc__)
    root, size = Path(sys.argv[1]), sys.argv[2] if len(sys.argv) == 3 else "medium"
    write(root, "train", 300, size, seed=1)
    write(root, "val", 60, size, seed=2)


if __name__ == "__main__":
    main()
