"""Pictures written to a run dir: labelled sample grids and confusion matrices (PIL only)."""

import colorsys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from PIL import Image, ImageDraw
from torchvision.utils import make_grid

from cvnets.runtime.flow import flow_to_color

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


def palette_for(n: int) -> list[list[int]]:
    """n distinct colours, black first (background): evenly spaced hues at two brightness levels."""
    colours = [[0, 0, 0]]
    for i in range(1, n):
        h = ((i - 1) * 0.618034) % 1.0
        r, g, b = colorsys.hsv_to_rgb(h, 0.85, 1.0 if i % 2 else 0.75)
        colours.append([round(255 * r), round(255 * g), round(255 * b)])
    return colours


def colourize(class_map: torch.Tensor, palette: Sequence[Sequence[int]]) -> Image.Image:
    """(H, W) class indices -> RGB picture; indices outside the palette (255 = ignore) are white."""
    lut = np.full((256, 3), 255, np.uint8)
    lut[: len(palette)] = np.asarray(palette, np.uint8)
    return Image.fromarray(lut[class_map.cpu().numpy().astype(np.uint8)])


def segmentation_panel(
    images: torch.Tensor, targets: torch.Tensor, preds: torch.Tensor, class_names: Sequence[str]
) -> Image.Image:
    """Rows of input | ground truth | prediction, with a colour legend of the classes below."""
    palette = palette_for(len(class_names))
    h, w = images.shape[-2:]
    pad, legend = 4, 16
    rows = len(images)
    height = rows * (h + pad) + pad + 16 + legend * len(class_names)
    canvas = Image.new("RGB", (3 * w + 4 * pad, height), WHITE)
    draw = ImageDraw.Draw(canvas)
    for c, title in enumerate(("input", "ground truth", "prediction")):
        draw.text((pad + c * (w + pad), 2), title, fill=(0, 0, 0))
    for r in range(rows):
        y = 16 + pad + r * (h + pad)
        pics = (to_pil(images[r]), colourize(targets[r], palette), colourize(preds[r], palette))
        for c, pic in enumerate(pics):
            canvas.paste(pic, (pad + c * (w + pad), y))
    y0 = 16 + pad + rows * (h + pad)
    for i, name in enumerate(class_names):
        y = y0 + i * legend
        draw.rectangle((pad, y, pad + 12, y + 12), fill=tuple(palette[i]), outline=(0, 0, 0))
        draw.text((pad + 18, y), f"{i}: {name}", fill=(0, 0, 0))
    return canvas


_CDNET_COLORS = {
    0: (0, 0, 0),
    50: (70, 70, 70),
    85: (40, 40, 120),
    170: (150, 150, 150),
    255: (255, 255, 255),
}


def bgs_panel(rows: Sequence[Sequence[torch.Tensor]]) -> Image.Image:
    """Background subtraction: per row frame | empty bg | recent bg | ground truth | prediction | errors.

    Ground truth in CDnet colours (white motion, grey unknown, dark grey shadow, blue outside the ROI);
    the prediction is the foreground probability; errors: white hit, red false alarm, blue miss.
    """
    tiles = []
    for frame, empty, recent, labels, prob in rows:
        lab = labels.cpu().numpy()
        gt = np.zeros((*lab.shape, 3), np.uint8)
        for value, colour in _CDNET_COLORS.items():
            gt[lab == value] = colour
        p = prob.detach().float().cpu().clamp(0, 1)
        pred = (p >= 0.5).numpy()
        err = np.zeros_like(gt)
        err[pred & (lab == 255)] = WHITE
        err[pred & ((lab == 0) | (lab == 50))] = RED
        err[~pred & (lab == 255)] = (60, 110, 255)
        as_tensor = [torch.from_numpy(a).permute(2, 0, 1).float() / 255 for a in (gt, err)]
        tiles += [frame, empty, recent, as_tensor[0], p.expand(3, -1, -1), as_tensor[1]]
    grid = to_pil(make_grid(torch.stack([t.cpu().float() for t in tiles]), nrow=6, padding=2, pad_value=0.3))
    header = Image.new("RGB", (grid.width, 14), (40, 40, 40))
    draw = ImageDraw.Draw(header)
    w = grid.width // 6
    for k, name in enumerate(("frame", "empty bg", "recent bg", "truth", "probability", "errors")):
        draw.text((k * w + 4, 1), name, fill=WHITE)
    out = Image.new("RGB", (grid.width, grid.height + 14))
    out.paste(header, (0, 0))
    out.paste(grid, (0, 14))
    return out


def detection_panel(
    images: torch.Tensor,
    targets: Sequence[dict],
    detections: torch.Tensor,
    counts: torch.Tensor,
    class_names: Sequence[str],
    scale: int = 2,
) -> Image.Image:
    """Per test image, side by side: true boxes | predicted boxes with scores (at the export thresholds)."""
    from cvnets.runtime.detection import draw_boxes

    k = len(class_names)
    tiles = []
    for image, target, dets, n in zip(images, targets, detections, counts.tolist(), strict=True):
        pic = to_pil(image)
        pic = pic.resize((pic.width * scale, pic.height * scale), Image.Resampling.NEAREST)
        truth = [
            {"class": class_names[c], "class_index": c, "box": [v * scale for v in b]}
            for b, c in zip(target["boxes"].tolist(), target["labels"].tolist(), strict=True)
        ]
        pred = [
            {
                "class": class_names[int(d[5])],
                "class_index": int(d[5]),
                "score": d[4],
                "box": [v * scale for v in d[:4]],
            }
            for d in dets[:n].tolist()
        ]
        tiles += [draw_boxes(pic, truth, k), draw_boxes(pic, pred, k)]
    w, h = tiles[0].size
    canvas = Image.new("RGB", (2 * w + 6, 14 + len(images) * (h + 2)), (40, 40, 40))
    draw = ImageDraw.Draw(canvas)
    draw.text((4, 1), "truth", fill=WHITE)
    draw.text((w + 10, 1), "prediction", fill=WHITE)
    for i, tile in enumerate(tiles):
        canvas.paste(tile, ((i % 2) * (w + 6), 14 + (i // 2) * (h + 2)))
    return canvas


def precision_recall_image(
    curves: dict[str, tuple[torch.Tensor, torch.Tensor]], size: int = 360
) -> Image.Image:
    """Precision against recall per class (COCO's 101 recall points at IoU 0.5), AP@0.5 in the legend."""
    from cvnets.runtime.detection import class_colour

    margin = 36
    img = Image.new("RGB", (size + margin + 120, size + margin + 10), WHITE)
    draw = ImageDraw.Draw(img)
    x0, y0 = margin, 10
    draw.rectangle((x0, y0, x0 + size, y0 + size), outline=(0, 0, 0))
    for t in (0.0, 0.5, 1.0):
        draw.text((x0 + t * size - 6, y0 + size + 4), f"{t:g}", fill=(0, 0, 0))
        draw.text((4, y0 + (1 - t) * size - 5), f"{t:g}", fill=(0, 0, 0))
    draw.text((x0 + size // 2 - 15, y0 + size + 16), "recall", fill=(0, 0, 0))
    draw.text((x0 + 4, y0 + 4), "precision", fill=(90, 90, 90))
    for k, (name, (recall, precision)) in enumerate(curves.items()):
        colour = class_colour(k, len(curves))
        pts = [
            (x0 + float(r) * size, y0 + (1 - float(p)) * size) for r, p in zip(recall, precision, strict=True)
        ]
        draw.line(pts, fill=colour, width=2)
        ap = float(precision.mean())
        draw.text((x0 + size + 8, y0 + 14 * k), f"{name} {ap:.3f}", fill=colour)
    return img


def flow_panel(rows: Sequence[Sequence[torch.Tensor]]) -> Image.Image:
    """Optical flow: per row frame 1 | frame 2 | true flow | predicted flow | EPE (white = 5 px or more).

    Both flows of a row share one colour scale (the largest true motion of that row, printed on it), so
    their colours compare; black marks pixels without ground truth.
    """
    tiles, scales = [], []
    for a, b, flow, pred, valid in rows:
        v = valid.cpu().numpy()
        gt = flow.cpu().numpy().transpose(1, 2, 0).copy()
        gt[~v] = np.inf
        pr = pred.detach().float().cpu().numpy().transpose(1, 2, 0)
        scale = float(np.hypot(*flow.cpu().numpy())[v].max()) if v.any() else 1.0
        epe = np.clip(np.hypot(*(pred.detach().float().cpu() - flow.cpu()).numpy()) / 5.0, 0, 1) * v
        images = [flow_to_color(gt, scale), flow_to_color(pr, scale)]
        as_tensor = [torch.from_numpy(x).permute(2, 0, 1).float() / 255 for x in images]
        err = torch.from_numpy(epe).float().expand(3, -1, -1)
        tiles += [a.cpu().float(), b.cpu().float(), *as_tensor, err]
        scales.append(scale)
    grid = to_pil(make_grid(torch.stack(tiles), nrow=5, padding=2, pad_value=0.3))
    header = Image.new("RGB", (grid.width, 14), (40, 40, 40))
    draw = ImageDraw.Draw(header)
    w = grid.width // 5
    for k, name in enumerate(("frame 1", "frame 2", "true flow", "predicted", "EPE (0-5 px)")):
        draw.text((k * w + 4, 1), name, fill=WHITE)
    out = Image.new("RGB", (grid.width, grid.height + 14))
    out.paste(header, (0, 0))
    out.paste(grid, (0, 14))
    draw = ImageDraw.Draw(out)
    h = (grid.height - 2) // max(1, len(rows))
    for r, scale in enumerate(scales):
        draw.text((2 * w + 6, 14 + r * h + 4), f"max {scale:.1f} px", fill=WHITE)
    return out
