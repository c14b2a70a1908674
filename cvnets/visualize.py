"""Pictures written to a run dir: labelled sample grids and confusion matrices (PIL only)."""

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from PIL import Image, ImageDraw
from torchvision.utils import make_grid

GREEN, RED, WHITE = (60, 200, 60), (230, 60, 60), (255, 255, 255)


def to_pil(image: torch.Tensor) -> Image.Image:
    """(C, H, W) float in [0, 1] -> RGB PIL image."""
    arr = (image.detach().cpu().clamp(0, 1) * 255).round().byte()
    if arr.shape[0] == 1:
        arr = arr.expand(3, -1, -1)
    return Image.fromarray(arr.permute(1, 2, 0).numpy())


def labelled_grid(
    images: torch.Tensor,
    labels: Sequence[str],
    ok: Sequence[bool] | None = None,
    scale: int = 2,
    cols: int = 8,
) -> Image.Image:
    """A grid of images, each with its caption below it, green/red when `ok` says right/wrong."""
    images = torch.nn.functional.interpolate(images, scale_factor=scale, mode="nearest")
    h, w = images.shape[-2:]
    caption = 12
    padded = torch.nn.functional.pad(images, (0, 0, 0, caption))
    grid = to_pil(make_grid(padded, nrow=cols, padding=2, pad_value=0.2))
    draw = ImageDraw.Draw(grid)
    for i, text in enumerate(labels):
        r, c = divmod(i, cols)
        x, y = 2 + c * (w + 2), 2 + r * (h + caption + 2) + h
        colour = WHITE if ok is None else (GREEN if ok[i] else RED)
        draw.text((x + 1, y), text, fill=colour)
    return grid


def confusion_matrix_image(matrix: np.ndarray, class_names: Sequence[str], cell: int = 36) -> Image.Image:
    """Rows are true classes, columns predictions; shade by row-normalized count, counts written in."""
    n = len(class_names)
    margin = 40
    img = Image.new("RGB", (margin + n * cell, margin + n * cell), WHITE)
    draw = ImageDraw.Draw(img)
    rows = matrix / np.maximum(matrix.sum(1, keepdims=True), 1)
    for i in range(n):
        draw.text((4, margin + i * cell + cell // 3), str(class_names[i])[:5], fill=(0, 0, 0))
        draw.text((margin + i * cell + 4, 4), str(class_names[i])[:5], fill=(0, 0, 0))
        for j in range(n):
            shade = int(255 * (1 - rows[i, j]))
            colour = (shade, shade, 255) if i == j else (255, shade, shade)
            box = (
                margin + j * cell,
                margin + i * cell,
                margin + (j + 1) * cell - 1,
                margin + (i + 1) * cell - 1,
            )
            draw.rectangle(box, fill=colour)
            text_colour = WHITE if rows[i, j] > 0.5 else (0, 0, 0)
            draw.text((box[0] + 3, box[1] + cell // 3), str(int(matrix[i, j])), fill=text_colour)
    draw.text((margin, margin - 14), "predicted ->", fill=(90, 90, 90))
    return img


def save_png(image: Image.Image, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    image.save(path)
    return path
