"""Optical flow datasets on disk: FlyingChairs, Middlebury, MPI Sintel and KITTI 2015, found by their layout.

    FlyingChairs  root/NNNNN_img1.ppm|png, NNNNN_img2.*, NNNNN_flow.flo  (+ NNNNN_occ.png, as cvnets writes)
    Middlebury    .../<scene>/flow10.flo with frame10.png, frame11.png beside it or in other-data/<scene>/
    Sintel        root/[training/]{clean|final}/<scene>/frame_NNNN.png, flow/<scene>/frame_NNNN.flo
                  (+ occlusions/<scene>/frame_NNNN.png)
    KITTI 2015    root/[training/]image_2/NNNNNN_10.png, NNNNNN_11.png, flow_occ/NNNNNN_10.png
                  (+ flow_noc/: the pixels in flow_occ but not in flow_noc are the occluded ones)

`.flo` I/O is the runtime's (`cvnets.runtime.flow`, numpy only); KITTI's 16-bit PNGs are here.
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from cvnets.errors import DataError
from cvnets.runtime.flow import flo_valid, read_flo

LAYOUTS = "FlyingChairs, Middlebury, Sintel or KITTI 2015"


@dataclass(frozen=True)
class FlowFiles:
    """One pair on disk; `key` names it for the hash split and in messages."""

    key: str
    image1: Path
    image2: Path
    flow: Path
    occlusion: Path | None = None  # a PNG, non-zero where frame-1 pixels are occluded
    noc: Path | None = None  # KITTI: flow_noc, whose valid pixels are the non-occluded ones


# ------------------------------------------------------------------------------------------------ KITTI
def read_kitti_flow(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """KITTI's 16-bit RGB PNG: u = (R - 2^15) / 64, v = (G - 2^15) / 64, B = 1 where the pixel has
    ground truth. Returns float32 (H, W, 2) and bool (H, W)."""
    try:
        import cv2  # Pillow cannot read 16-bit RGB PNGs

        raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    except Exception as e:
        raise DataError(f"{path}: cannot read ({e})") from e
    if raw is None:
        raise DataError(f"{path}: not a readable PNG")
    if raw.ndim != 3 or raw.shape[2] != 3 or raw.dtype != np.uint16:
        raise DataError(f"{path}: a KITTI flow PNG is 16-bit RGB, got {raw.dtype} with shape {raw.shape}")
    raw = raw[..., ::-1].astype(np.float32)  # OpenCV reads BGR
    flow = (raw[..., :2] - 2**15) / 64.0
    return flow, raw[..., 2] > 0


def write_kitti_flow(path: Path, flow: np.ndarray, valid: np.ndarray) -> Path:
    """Write flow (H, W, 2) and validity (H, W) in KITTI's 16-bit PNG encoding."""
    import cv2

    encoded = np.clip(np.rint(np.asarray(flow, np.float64) * 64 + 2**15), 0, 2**16 - 1)
    rgb = np.concatenate([encoded, np.asarray(valid, np.float64)[..., None]], 2).astype(np.uint16)
    if not cv2.imwrite(str(path), rgb[..., ::-1]):
        raise DataError(f"{path}: cannot write")
    return path


# ------------------------------------------------------------------------------------------- layouts
def _image(folder: Path, stem: str) -> Path | None:
    for suffix in (".png", ".ppm", ".jpg", ".jpeg", ".bmp", ".tif"):
        if (folder / f"{stem}{suffix}").is_file():
            return folder / f"{stem}{suffix}"
    return None


def _partner(path: Path, what: str) -> Path:
    raise DataError(f"{path}: its partner {what} is missing")


def _kitti(root: Path) -> list[FlowFiles]:
    images, flows, noc = root / "image_2", root / "flow_occ", root / "flow_noc"
    pairs = []
    for flow in sorted(flows.glob("*_10.png")):
        stem = flow.stem[:-3]
        a, b = images / f"{stem}_10.png", images / f"{stem}_11.png"
        for p in (a, b):
            if not p.is_file():
                _partner(flow, f"frame {p}")
        n = noc / flow.name
        pairs.append(FlowFiles(stem, a, b, flow, noc=n if n.is_file() else None))
    return pairs


def _sintel(root: Path, pass_name: str) -> list[FlowFiles]:
    pairs = []
    frames_root, occ_root = root / pass_name, root / "occlusions"
    if not frames_root.is_dir():
        raise DataError(
            f"{root}: Sintel layout without a {pass_name}/ folder (data.sintel_pass: clean|final)"
        )
    for flow in sorted((root / "flow").glob("*/frame_*.flo")):
        scene, number = flow.parent.name, int(flow.stem.split("_")[1])
        a = frames_root / scene / f"frame_{number:04d}.png"
        b = frames_root / scene / f"frame_{number + 1:04d}.png"
        for p in (a, b):
            if not p.is_file():
                _partner(flow, f"frame {p}")
        occ = occ_root / scene / f"frame_{number:04d}.png"
        pairs.append(FlowFiles(f"{scene}/{number:04d}", a, b, flow, occ if occ.is_file() else None))
    return pairs


def _chairs(root: Path) -> list[FlowFiles]:
    pairs = []
    for flow in sorted(root.glob("*_flow.flo")):
        stem = flow.name[: -len("_flow.flo")]
        a, b = _image(root, f"{stem}_img1"), _image(root, f"{stem}_img2")
        if a is None or b is None:
            _partner(flow, f"frame {root / stem}_img{1 if a is None else 2}.ppm|png")
        occ = root / f"{stem}_occ.png"
        pairs.append(FlowFiles(stem, a, b, flow, occ if occ.is_file() else None))
    return pairs


def _middlebury(root: Path) -> list[FlowFiles]:
    pairs = []
    for flow in sorted(root.rglob("flow10.flo")):
        candidates = [flow.parent]
        parts = flow.parent.parts
        if "other-gt-flow" in parts:
            i = parts.index("other-gt-flow")
            candidates.append(Path(*parts[:i], "other-data", *parts[i + 1 :]))
        for folder in candidates:
            a, b = _image(folder, "frame10"), _image(folder, "frame11")
            if a is not None and b is not None:
                break
        else:
            _partner(flow, f"frames frame10.png and frame11.png in {' or '.join(map(str, candidates))}")
        pairs.append(FlowFiles(str(flow.parent.relative_to(root)), a, b, flow))
    return pairs


def find_pairs(root: Path, sintel_pass: str = "clean") -> tuple[str, list[FlowFiles]]:
    """The layout of `root` and its pairs, in a stable order; a DataError naming what was expected."""
    for base in (root, root / "training"):
        if (base / "image_2").is_dir() and (base / "flow_occ").is_dir():
            return "kitti", _kitti(base)
        if (base / "flow").is_dir() and any((base / p).is_dir() for p in ("clean", "final")):
            return "sintel", _sintel(base, sintel_pass)
    for base in (root, root / "data"):
        if base.is_dir() and any(base.glob("*_flow.flo")):
            return "chairs", _chairs(base)
    if any(root.rglob("flow10.flo")):
        return "middlebury", _middlebury(root)
    raise DataError(
        f"{root}: no optical flow pairs found; expected a {LAYOUTS} layout (see `data=folder` in README)"
    )


# ------------------------------------------------------------------------------------------- reading
def read_rgb(path: Path) -> np.ndarray:
    """uint8 (H, W, 3); grey frames are replicated, 16-bit ones scaled."""
    try:
        with Image.open(path) as im:
            im.load()
            if im.mode in ("I;16", "I;16B", "I;16L", "I"):
                im = Image.fromarray((np.asarray(im, np.float32) / 257).clip(0, 255).astype(np.uint8))
            return np.asarray(im.convert("RGB"))
    except (OSError, ValueError) as e:
        raise DataError(f"{path}: not a readable image ({e})") from e


def read_mask(path: Path) -> np.ndarray:
    try:
        with Image.open(path) as im:
            return np.asarray(im.convert("L")) > 0
    except (OSError, ValueError) as e:
        raise DataError(f"{path}: not a readable mask ({e})") from e


def read_pair(files: FlowFiles) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """(frame1, frame2 uint8 (H, W, 3), flow float32 (H, W, 2), valid bool, occluded bool or None)."""
    a, b = read_rgb(files.image1), read_rgb(files.image2)
    if files.flow.suffix.lower() == ".png":
        flow, valid = read_kitti_flow(files.flow)
    else:
        flow = read_flo(files.flow)
        valid = flo_valid(flow)
        flow = np.where(valid[..., None], flow, 0).astype(np.float32)
    if a.shape != b.shape:
        raise DataError(
            f"{files.image2}: {b.shape[1]}x{b.shape[0]}, but {files.image1} is {a.shape[1]}x{a.shape[0]}"
        )
    if flow.shape[:2] != a.shape[:2]:
        raise DataError(
            f"{files.flow}: flow is {flow.shape[1]}x{flow.shape[0]}, its frames {a.shape[1]}x{a.shape[0]}"
        )
    occluded = None
    if files.occlusion is not None:
        occluded = read_mask(files.occlusion)
    elif files.noc is not None:
        _, visible = read_kitti_flow(files.noc)
        occluded = valid & ~visible
    if occluded is not None and occluded.shape != valid.shape:
        raise DataError(f"{files.occlusion or files.noc}: occlusion mask size differs from {files.flow}")
    return a, b, flow, valid, occluded
