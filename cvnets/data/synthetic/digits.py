"""Procedural MNIST-style handwritten digits: 28x28 grayscale, white ink on black, classes 0-9.

Each class has several pen-stroke templates (writing styles) authored as smooth splines in a 0-100 box. Per
sample: the proportions of its parts varied (its middle moved up or down, left or right), jittered control
points, a random affine (aspect, slant, rotation up to 15 deg), a smooth elastic displacement of the dense
pen positions, then MNIST-like normalisation (the inked digit spans ~17-21 px on its longest side, centre of
mass at the image centre). Strokes are a sum of Gaussian pen dabs; being separable, the whole image is one
small matrix product (~70 us per sample on one core). A saturating curve turns dab density into flat-topped,
anti-aliased strokes of varying width and softness; ink intensity and faint noise come from random crops of
fixed textures. Some digits are then seen through a low-resolution scan (area-downsampled so the digit spans
7-14 px, upsampled back), as small digits in photos and coarse scans are. `Handwriting` names each of these
sources of variety, so each can be switched off and its worth measured on real digits
(benchmarks/classification.py).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, fields

import numpy as np

from cvnets.data.synthetic import sample_rng

CLASS_NAMES: tuple[str, ...] = tuple(str(i) for i in range(10))
IMAGE_SIZE = 28

# Writing styles per class as (weight, spec). Spec: points "x y" (0-100, y down) separated by ",";
# "|" is a sharp corner (the next piece starts at the corner point); ";" starts a new pen stroke.
_STYLES: dict[int, list[tuple[float, str]]] = {
    0: [
        (1.0, "55 2, 30 8, 14 35, 15 70, 35 96, 62 97, 82 72, 86 38, 72 10, 50 3, 38 8"),
        (1.0, "40 5, 70 5, 88 35, 85 72, 60 97, 32 95, 14 65, 15 30, 35 6, 52 3"),
        (0.6, "60 4, 35 4, 18 30, 20 75, 45 98, 75 90, 84 55, 78 20, 55 2"),
        (0.5, "50 3, 25 12, 13 45, 20 80, 45 98, 72 92, 86 60, 82 25, 62 5"),
    ],
    1: [
        (2.0, "52 0, 50 50, 48 100"),
        (1.0, "44 16, 56 0 | 54 100"),
        (0.5, "44 16, 56 0 | 54 100; 30 100, 78 100"),
        (1.0, "20 40, 58 0 | 56 100"),  # the continental 1: a long up-stroke into the stem
        (0.3, "20 40, 58 0 | 56 100; 32 100, 80 100"),
    ],
    2: [
        (1.5, "12 25, 28 5, 55 0, 80 12, 82 35, 62 62, 35 85, 10 100 | 90 98"),
        (
            1.0,
            "15 22, 35 3, 62 2, 80 20, 72 45, 48 68, 28 86, 14 96, 8 88, 16 80, 28 86, 42 96, 62 99, 90 95",
        ),
        (0.7, "10 15, 30 2, 60 0, 78 12, 75 32, 10 100 | 92 100"),
        (0.7, "15 20, 35 2, 65 2, 82 20, 75 45, 50 70, 25 90, 15 100, 40 96, 70 98, 92 94"),
        # the diagonal swung into a large loop before the base, as many writers do (a third of the height)
        (
            1.0,
            "10 22, 30 3, 60 0, 84 14, 82 38, 60 58, 40 72, 22 88, 14 100, 2 90, 4 70, 18 62, 32 70, 40 84, "
            "52 97, 72 100, 95 96",
        ),
    ],
    3: [
        (1.5, "15 12, 40 0, 70 2, 82 18, 72 36, 45 46 | 72 52, 85 72, 75 92, 48 100, 15 90"),
        (1.0, "18 10, 45 0, 75 8, 78 28, 55 43, 42 47, 58 49, 80 60, 82 82, 55 100, 15 92"),
        (0.5, "15 2, 82 2 | 45 40 | 75 52, 85 75, 70 95, 42 100, 12 88"),
    ],
    4: [
        (1.5, "35 0, 8 62 | 92 62; 72 28, 72 100"),
        (1.0, "70 100, 70 0 | 5 65 | 95 65"),
        (1.0, "15 0, 12 55 | 90 52; 72 5, 72 100"),
    ],
    5: [
        (1.5, "25 2, 20 45 | 50 37, 78 45, 85 68, 75 90, 48 100, 12 90; 25 2, 85 0"),
        (1.0, "85 0, 25 2 | 20 45 | 50 37, 78 45, 85 68, 75 90, 48 100, 12 90"),
        # the belly curled back in at its end
        (0.7, "25 2, 20 45 | 50 37, 78 45, 86 68, 76 92, 50 100, 24 94, 16 80; 25 2, 85 0"),
    ],
    6: [
        (1.5, "72 0, 40 15, 18 45, 12 72, 25 95, 55 100, 80 82, 78 60, 55 50, 30 55, 14 72"),
        (1.0, "65 0, 40 30, 20 62, 18 85, 35 100, 65 98, 82 80, 70 58, 45 55, 22 68"),
        (0.7, "80 5, 50 0, 25 20, 12 55, 18 88, 45 100, 75 92, 85 70, 70 52, 45 50, 25 62"),
        # a straight stem into a low loop
        (0.8, "80 0, 52 30, 28 62, 16 86, 30 100, 56 98, 68 82, 58 66, 36 66, 20 78"),
    ],
    7: [
        (1.5, "5 5, 95 2 | 42 100"),
        (1.2, "5 5, 95 2 | 42 100; 30 55, 78 52"),
        (1.0, "5 8, 50 4, 92 2 | 70 35, 55 65, 48 100"),
        (0.4, "8 22, 8 5 | 90 2 | 45 100"),
        (0.8, "5 8, 50 4, 92 2 | 70 35, 55 65, 48 100; 28 56, 82 52"),  # continental: crossed, curved stem
    ],
    8: [
        (1.0, "78 12, 50 0, 22 12, 25 35, 50 48, 78 65, 80 88, 50 100, 20 88, 22 65, 50 48, 75 32, 78 12"),
        (1.0, "30 10, 50 0, 75 10, 72 32, 50 48, 25 65, 22 88, 50 100, 78 88, 75 65, 50 48, 28 32, 30 10"),
        (0.4, "72 10, 48 0, 24 10, 24 32, 50 48, 78 66, 80 90, 50 100, 20 90, 22 66, 50 48, 72 32, 78 18"),
        (
            0.7,
            "50 0, 25 12, 25 35, 50 45, 75 35, 75 12, 50 0, 40 3; "
            "50 45, 20 60, 18 85, 50 100, 82 85, 80 60, 50 45",
        ),
        # one stroke, the lower loop narrow (written fast, it collapses towards a line)
        (0.6, "75 10, 50 0, 25 10, 28 32, 50 48, 64 66, 62 90, 50 100, 38 90, 36 66, 50 48, 72 30, 75 10"),
    ],
    9: [
        (1.5, "80 15, 55 0, 25 8, 15 28, 30 45, 55 45, 78 32, 82 15 | 78 60, 72 100"),
        (1.0, "80 15, 55 0, 25 8, 15 28, 30 45, 55 45, 78 32, 82 15 | 82 55, 72 88, 50 100, 30 92"),
        (0.7, "78 12, 50 0, 20 10, 18 35, 45 45, 72 32, 80 10 | 50 100"),
        (0.7, "80 18, 60 2, 30 5, 15 25, 25 45, 50 48, 75 38; 82 5, 80 50, 72 100"),
        (1.0, "78 12, 55 0, 30 6, 22 20, 35 33, 60 32, 78 20, 80 8 | 76 45, 70 80, 55 98, 30 100, 12 90"),
        # the tail hooking left along the baseline
        (0.7, "80 15, 55 0, 25 8, 15 28, 30 45, 55 45, 78 32, 82 15 | 80 62, 74 92, 58 100, 32 100, 15 97"),
    ],
}


@dataclass(frozen=True)
class Handwriting:
    """What varies between generated digits; the defaults are all on (ablations switch one off)."""

    styles: bool = True  # every writing style of a class (False: only its first, most common one)
    slant: bool = True  # random aspect, slant and rotation (False: upright, as drawn in the template)
    elastic: bool = True  # smooth elastic warp of the pen path
    pressure: bool = True  # pen pressure along the stroke: strokes thin and thicken
    proportions: bool = True  # the parts resized against each other (where a waist, a join or a bar sits)
    min_width: float = 0.45  # pen width range: Gaussian dab sigma in pixels at 28x28
    max_width: float = 1.5
    lowres: float = 0.5  # share of digits seen through a low-resolution scan (the digit 7-14 px across)
    framing: bool = True  # size and position spread around MNIST's framing (False: 16 px, centred)

    def __post_init__(self) -> None:
        if not 0 < self.min_width <= self.max_width:
            raise ValueError(f"need 0 < min_width <= max_width, got {self.min_width}, {self.max_width}")
        if not 0 <= self.lowres <= 1:
            raise ValueError(f"lowres is a share in [0, 1], got {self.lowres}")

    @classmethod
    def names(cls) -> list[str]:
        return [f.name for f in fields(cls)]


DEFAULT_HANDWRITING = Handwriting()
_SPACING = 2.8  # template units (of 100) between dense pen dabs; ~0.5 px after normalisation
_MAX_SIZE = 256  # bounded by the noise textures
_ARANGE = np.arange(_MAX_SIZE, dtype=np.float32)


def _piece_basis(pts: np.ndarray) -> np.ndarray:
    """Linear map (K, n) from a piece's n control points to dense samples on a smooth spline through them.

    Hermite spline with chord-weighted Catmull-Rom tangents (no overshoot on uneven spacing) and natural
    ends; the last control point is excluded so pieces can be chained. Linear, so jitter is one matmul.
    """
    n = len(pts)
    e = np.eye(n)
    d = np.maximum(np.linalg.norm(np.diff(pts, axis=0), axis=1), 1e-6)
    # tangent of segment i at its start (t_out) and at its end (t_in)
    t_out = [e[1] - e[0]] + [(e[i + 1] - e[i - 1]) * d[i] / (d[i - 1] + d[i]) for i in range(1, n - 1)]
    t_in = [(e[i + 2] - e[i]) * d[i] / (d[i] + d[i + 1]) for i in range(n - 2)] + [e[n - 1] - e[n - 2]]
    if n > 2:  # natural ends: the curve leaves/arrives along a parabola, not along the chord
        t_out[0] = 2 * (e[1] - e[0]) - t_in[0]
        t_in[-1] = 2 * (e[n - 1] - e[n - 2]) - t_out[-1]
    rows = []
    for i in range(n - 1):
        k = max(2, math.ceil(d[i] / _SPACING))
        t = np.arange(k)[:, None] / k
        t2, t3 = t * t, t * t * t
        h00, h10, h01, h11 = 2 * t3 - 3 * t2 + 1, t3 - 2 * t2 + t, 3 * t2 - 2 * t3, t3 - t2
        rows.append(h00 * e[i] + h10 * t_out[i] + h01 * e[i + 1] + h11 * t_in[i])
    return np.concatenate(rows)


@dataclass(frozen=True)
class _Template:
    """One writing style, precomputed: homogeneous control points, dense basis and stroke-continuity mask."""

    ctrl: np.ndarray  # (3, C) control points in 0-1 units, last row ones (so affine maps are one matmul)
    basis: np.ndarray  # (C, K) dense pen positions = ctrl @ basis (rows of basis.T sum to 1)
    link: np.ndarray  # (K-1,) 1 where dense points k, k+1 belong to the same stroke, else 0


def _build(spec: str) -> _Template:
    """Parse a style spec and precompute its spline basis (block-diagonal over strokes)."""
    ctrl: list[list[float]] = []
    blocks: list[tuple[int, np.ndarray]] = []  # (first control column, basis rows)
    stroke_rows: list[int] = []
    for stroke in spec.split(";"):
        rows = 0
        for j, piece in enumerate(stroke.split("|")):
            first = len(ctrl) - 1 if j else len(ctrl)  # a corner piece starts at the previous end point
            ctrl.extend([float(v) for v in p.split()] for p in piece.split(","))
            blocks.append((first, _piece_basis(np.array(ctrl[first:]))))
            rows += len(blocks[-1][1])
        blocks.append((len(ctrl) - 1, np.ones((1, 1))))  # the stroke's final point
        stroke_rows.append(rows + 1)
    basis = np.zeros((sum(stroke_rows), len(ctrl)))
    r = 0
    for first, b in blocks:
        basis[r : r + len(b), first : first + b.shape[1]] = b
        r += len(b)
    link = np.ones(len(basis) - 1)
    link[np.cumsum(stroke_rows)[:-1] - 1] = 0.0
    ctrl_h = np.concatenate([np.array(ctrl).T / 100.0, np.ones((1, len(ctrl)))])
    return _Template(ctrl_h, np.ascontiguousarray(basis.T), link)


_TEMPLATES: list[list[_Template]] = [[_build(s) for _, s in _STYLES[k]] for k in range(10)]
_CUM_WEIGHTS: list[list[float]] = [np.cumsum([w for w, _ in _STYLES[k]]).tolist() for k in range(10)]
# elastic waves: rows (fx, fy, phase) = u * scale + offset; up to 1.6 cycles per digit height
_WAVE_SCALE = np.array([[3.2, 3.2, 1.0]] * 3) * (2 * np.pi)
_WAVE_OFFSET = np.array([[-1.6, -1.6, 0.0]] * 3) * (2 * np.pi)
# wave mixing: rows (dx, dy, 0, pressure) = (u - 0.5) * scale; the zero row keeps points homogeneous
_MIX_SCALE = np.array([[0.07] * 3, [0.07] * 3, [0.0] * 3, [0.25] * 3])
# fixed noise textures (deterministic in every process); samples use random crops of them
_NOISE_RNG = np.random.default_rng(12345)
_NOISE_MUL = 1.0 - 0.1 * _NOISE_RNG.random((_MAX_SIZE, _MAX_SIZE), dtype=np.float32)  # ink intensity texture
_NOISE_ADD = 0.03 * _NOISE_RNG.random((_MAX_SIZE, _MAX_SIZE), dtype=np.float32)  # faint background speckle


def _fit(offset: float, lo: float, hi: float, size: int, width: float) -> float:
    """Shift a centre-of-mass offset just enough that the stroke span [lo, hi] + ink stays in the frame."""
    margin = max(2.5, 1.0 + 2.0 * width) * size / 28.0  # a pen of `width` (dab sigma, px) inks ~2 sigma out
    return offset + max(0.0, margin - (lo + offset)) - max(0.0, hi + offset - (size - 1 - margin))


def render_digit(
    rng: np.random.Generator, label: int, size: int = IMAGE_SIZE, style: Handwriting = DEFAULT_HANDWRITING
) -> np.ndarray:
    """Render one random handwritten-looking digit `label` as float32 (size, size) in [0, 1]."""
    if not 0 <= label < 10 or not 8 <= size <= _MAX_SIZE:
        raise ValueError(f"need 0 <= label < 10 and 8 <= size <= {_MAX_SIZE}, got {label=}, {size=}")
    cum = _CUM_WEIGHTS[label]
    uu = rng.random(40)  # 0 style, 1 jitter, 2-22 waves, 23-36 affine, size, pen, position, ink, 37-39 scan
    u = uu.tolist()
    pick = min(bisect.bisect(cum, u[0] * cum[-1]), len(cum) - 1) if style.styles else 0
    tpl = _TEMPLATES[label][pick]
    # jitter control points, then affine (aspect 0.5-1.25 log-uniform: narrow writing is common; slant
    # with right-leaning bias; small rotation)
    ctrl = tpl.ctrl.copy()
    jitter = rng.standard_normal((2, ctrl.shape[1])) * (0.02 + 0.03 * u[1])
    # proportions: writers place the middle of a digit higher or lower (and further left or right), so its
    # parts grow against each other: an 8's waist, a 5's stem-belly join, a 4's or 7's bar, a 6's or 9's
    # loop against its stroke. One smooth monotone remap per axis, 4t(1 - t) peaking at the middle. Drawn
    # last, so that without it every digit is the one the generator drew before it existed.
    pa, pb = (rng.random(2) - 0.5).tolist()
    if style.proportions:
        ctrl[1] += 0.3 * pa * 4 * ctrl[1] * (1 - ctrl[1])  # the middle moves by up to 15% of the height
        ctrl[0] += 0.2 * pb * 4 * ctrl[0] * (1 - ctrl[0])  # and by up to 10% of the width
    ctrl[:2] += jitter
    if style.slant:
        aspect, shear, rot = 0.5 * 2.5 ** u[23], -0.3 + 0.8 * u[24], (u[25] - 0.5) * 0.52
    else:
        aspect, shear, rot = 1.0, 0.0, 0.0
    c, s = math.cos(rot), math.sin(rot)
    affine = np.array([[c * aspect, -c * shear - s, 0.0], [s * aspect, c - s * shear, 0.0], [0.0, 0.0, 1.0]])
    pts = (affine @ ctrl) @ tpl.basis  # (3, K) homogeneous dense pen positions
    # smooth elastic warp and pen pressure, both from three random plane waves
    waves = np.sin((uu[2:11].reshape(3, 3) * _WAVE_SCALE + _WAVE_OFFSET) @ pts)
    mix = ((uu[11:23].reshape(4, 3) - 0.5) * _MIX_SCALE) @ waves
    if style.elastic:
        pts += mix[:3]
    # ink per dab = arc length to the next dab (0 across pen lifts) x pressure
    d = pts[:2, 1:] - pts[:2, :-1]
    w = np.hypot(d[0], d[1])
    w *= tpl.link
    if style.pressure:
        w += w * mix[3, :-1]
    pts = pts[:, :-1]
    # MNIST-like normalisation: longest side 14-17.5 px (ink ~17-21 px), centre of mass to the image centre
    (x0, y0), (x1, y1) = pts[:2].min(1).tolist(), pts[:2].max(1).tolist()
    mx, my, mass = (pts @ w).tolist()
    px = size / 28.0
    spread = 1.0 if style.framing else 0.0
    scale = (16.0 + 3.5 * (u[26] - 0.5) * spread) * px / max(x1 - x0, y1 - y0)
    # pen: separable Gaussian dabs, per-axis widths (a nib). Work in pixel units scaled by 1/(sqrt(2) sigma)
    width = style.min_width + (style.max_width - style.min_width) * u[27]
    sigma = width * px * math.sqrt(2.0)
    kx, ky = 1.0 / (sigma * (0.85 + 0.3 * u[28])), 1.0 / (sigma * (0.85 + 0.3 * u[29]))
    dx, dy = (u[30] - 0.5) * 1.4 * px * spread, (u[31] - 0.5) * 1.4 * px * spread
    cx = _fit((size - 1) / 2.0 + dx - mx / mass * scale, x0 * scale, x1 * scale, size, width)
    cy = _fit((size - 1) / 2.0 + dy - my / mass * scale, y0 * scale, y1 * scale, size, width)
    to_px = np.array([[kx * scale, 0.0, kx * cx], [0.0, ky * scale, ky * cy]])
    grid = np.array([[kx], [ky]], np.float32) * _ARANGE[:size]  # scaled pixel centres per axis
    g = grid[:, :, None] - (to_px @ pts).astype(np.float32)[:, None, :]  # (2, size, K)
    g *= g
    np.minimum(g, np.float32(30.0), out=g)  # float32 exp of large negatives is subnormal and ~10x slower
    g *= np.float32(-1.0)
    np.exp(g, out=g)
    w *= scale * math.sqrt(kx * ky / math.pi)  # dab weight: centreline density ~1 x pressure
    density = (g[1] * w.astype(np.float32)) @ g[0].T  # (y, x)
    density *= np.float32(2.5 + 3.5 * u[32])
    img = np.tanh(density, out=density)
    if u[37] < style.lowres:
        img = _coarse_scan(img, u[38], u[39])
    # ink intensity, plus mild multiplicative and additive noise from random crops of fixed textures
    oy, ox = int(u[33] * (_MAX_SIZE - size)), int(u[34] * (_MAX_SIZE - size))
    img *= _NOISE_MUL[oy : oy + size, ox : ox + size]
    img *= np.float32(0.92 + 0.05 * u[35])
    img += _NOISE_ADD[oy : oy + size, ox : ox + size] * np.float32(u[36])
    return img


def _coarse_scan(img: np.ndarray, u_size: float, u_method: float) -> np.ndarray:
    """The digit as a coarse scan sees it: area-averaged to 10-20 px for the whole field (the digit 7-14
    px across), interpolated back (bilinear or bicubic), its peak ink restored (a scanner's contrast)."""
    import cv2

    size = img.shape[0]
    low = max(4, round(size * (10 + 10 * u_size) / 28))
    small = cv2.resize(img, (low, low), interpolation=cv2.INTER_AREA)
    method = cv2.INTER_LINEAR if u_method < 0.5 else cv2.INTER_CUBIC
    back = np.clip(cv2.resize(small, (size, size), interpolation=method), 0, None)
    return np.minimum(back * np.float32(1.0 / max(float(back.max()), 0.3)), 1.0, dtype=np.float32)


def digit_sample(
    seed: int, split: str, index: int, size: int = IMAGE_SIZE, style: Handwriting = DEFAULT_HANDWRITING
) -> tuple[np.ndarray, int]:
    """Sample `index` of a split: label index % 10 (exactly balanced), image from its own random stream."""
    label = index % 10
    return render_digit(sample_rng(seed, split, index), label, size, style), label
