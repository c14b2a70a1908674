"""Procedural MNIST-style handwritten digits: 28x28 grayscale, white ink on black, classes 0-9.

Each class has several pen-stroke templates (writing styles) authored as smooth splines in a 0-100 box.
Per sample the control points are jittered, the dense stroke points get a smooth elastic displacement and
a random affine (aspect, slant, rotation), then are normalised like MNIST (longest side of the digit to a
~20 px box, centre of mass at the image centre). Strokes are rendered as a sum of Gaussian pen dabs, which
is separable, so the whole image is one small matrix product; a saturating curve turns the dab density
into a flat-topped, anti-aliased stroke whose width and softness vary per sample.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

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
        (0.25, "44 16, 56 0 | 54 100; 30 100, 78 100"),
    ],
    2: [
        (1.5, "12 25, 28 5, 55 0, 80 12, 82 35, 62 62, 35 85, 10 100 | 90 98"),
        (
            1.0,
            "15 22, 35 3, 62 2, 80 20, 72 45, 48 68, 28 86, 14 96, 8 88, 16 80, 28 86, 42 96, 62 99, 90 95",
        ),
        (0.7, "10 15, 30 2, 60 0, 78 12, 75 32, 10 100 | 92 100"),
        (0.7, "15 20, 35 2, 65 2, 82 20, 75 45, 50 70, 25 90, 15 100, 40 96, 70 98, 92 94"),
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
    ],
    6: [
        (1.5, "72 0, 40 15, 18 45, 12 72, 25 95, 55 100, 80 82, 78 60, 55 50, 30 55, 14 72"),
        (1.0, "65 0, 40 30, 20 62, 18 85, 35 100, 65 98, 82 80, 70 58, 45 55, 22 68"),
        (0.7, "80 5, 50 0, 25 20, 12 55, 18 88, 45 100, 75 92, 85 70, 70 52, 45 50, 25 62"),
    ],
    7: [
        (1.5, "5 5, 95 2 | 42 100"),
        (0.7, "5 5, 95 2 | 42 100; 30 55, 78 52"),
        (1.0, "5 8, 50 4, 92 2 | 70 35, 55 65, 48 100"),
        (0.4, "8 22, 8 5 | 90 2 | 45 100"),
    ],
    8: [
        (1.0, "78 12, 50 0, 22 12, 25 35, 50 48, 78 65, 80 88, 50 100, 20 88, 22 65, 50 48, 75 32, 78 12"),
        (1.0, "30 10, 50 0, 75 10, 72 32, 50 48, 25 65, 22 88, 50 100, 78 88, 75 65, 50 48, 28 32, 30 10"),
        (0.4, "72 10, 48 0, 24 10, 24 32, 50 48, 78 66, 80 90, 50 100, 20 90, 22 66, 50 48, 72 32, 78 18"),
        (
            0.7,
            "50 0, 25 12, 25 35, 50 45, 75 35, 75 12, 50 0, 40 3; 50 45, 20 60, 18 85, 50 100, 82 85, 80 60, 50 45",
        ),
    ],
    9: [
        (1.5, "80 15, 55 0, 25 8, 15 28, 30 45, 55 45, 78 32, 82 15 | 78 60, 72 100"),
        (1.0, "80 15, 55 0, 25 8, 15 28, 30 45, 55 45, 78 32, 82 15 | 82 55, 72 88, 50 100, 30 92"),
        (0.7, "78 12, 50 0, 20 10, 18 35, 45 45, 72 32, 80 10 | 50 100"),
        (0.7, "80 18, 60 2, 30 5, 15 25, 25 45, 50 48, 75 38; 82 5, 80 50, 72 100"),
    ],
}

_SPACING = 2.8  # template units (of 100) between dense pen dabs; ~0.5 px after normalisation
_GRID = np.tile(np.arange(256.0), (2, 1))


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
# elastic waves: rows (fx, fy, phase) = u * scale + offset; frequencies up to 1.3 cycles per digit height
_WAVE_SCALE = np.array([[2.6, 2.6, 1.0]] * 3) * (2 * np.pi)
_WAVE_OFFSET = np.array([[-1.3, -1.3, 0.0]] * 3) * (2 * np.pi)
# wave mixing: rows (dx, dy, pressure) = (u - 0.5) * scale
_MIX_SCALE = np.array([[0.08] * 3, [0.08] * 3, [0.25] * 3])
# fixed noise texture (deterministic, shared by all processes); samples use random crops of it
_NOISE = np.random.default_rng(12345).random((256, 256), dtype=np.float32)


def render_digit(rng: np.random.Generator, label: int, size: int = IMAGE_SIZE) -> np.ndarray:
    """Render one random handwritten-looking digit `label` as float32 (size, size) in [0, 1]."""
    cum = _CUM_WEIGHTS[label]
    uu = rng.random(40)
    u = uu.tolist()
    tpl = _TEMPLATES[label][min(bisect.bisect(cum, u[0] * cum[-1]), len(cum) - 1)]
    # jitter control points, then affine (aspect, slant with right-leaning bias, small rotation)
    ctrl = tpl.ctrl.copy()
    ctrl[:2] += rng.standard_normal((2, ctrl.shape[1])) * (0.02 + 0.03 * u[1])
    aspect, shear, rot = 0.7 + 0.6 * u[20], -0.3 + 0.8 * u[21], (u[22] - 0.5) * 0.5
    c, s = math.cos(rot), math.sin(rot)
    affine = np.array([[c * aspect, -c * shear - s, 0.0], [s * aspect, c - s * shear, 0.0], [0.0, 0.0, 1.0]])
    pts = (affine @ ctrl) @ tpl.basis  # (3, K) homogeneous dense pen positions
    # smooth elastic warp and pen pressure from three random plane waves
    waves = np.sin((uu[2:11].reshape(3, 3) * _WAVE_SCALE + _WAVE_OFFSET) @ pts)
    mix = ((uu[11:20].reshape(3, 3) - 0.5) * _MIX_SCALE) @ waves  # rows: dx, dy, pressure
    xy = pts[:2] + mix[:2]
    # MNIST-like normalisation: longest side to ~17 px (ink ~20 px), centre of mass to the image centre
    d = xy[:, 1:] - xy[:, :-1]
    w = np.hypot(d[0], d[1]) * tpl.link * (1.0 + mix[2, :-1])  # ink per dab: arc length x pressure
    xy = xy[:, :-1]
    ext = xy.max(1) - xy.min(1)
    px = size / 28.0
    scale = (14.0 + 3.5 * u[23]) * px / max(ext[0], ext[1])
    com = (xy @ w) / w.sum()
    centre = (size - 1) / 2.0
    # pen: separable Gaussian dabs (per-axis width acts like a nib), computed in pre-scale units
    sigma = (0.5 + 0.5 * u[26]) * px / scale
    sx, sy = sigma * (0.85 + 0.3 * u[27]), sigma * (0.85 + 0.3 * u[28])
    off = np.array([[com[0] + (u[24] - 0.5) * 1.4 * px / scale], [com[1] + (u[25] - 0.5) * 1.4 * px / scale]])
    grid = (_GRID[:, :size] - centre) / scale + off  # (2, size) pixel centres in pre-scale units
    g = grid[:, :, None].astype(np.float32) - xy[:, None, :].astype(np.float32)
    g *= g
    g *= np.array([[[-0.5 / (sx * sx)]], [[-0.5 / (sy * sy)]]], np.float32)
    # clamp: float32 exp of large negatives yields subnormals, which are ~10x slower
    np.maximum(g, np.float32(-30.0), out=g)
    np.exp(g, out=g)
    w = (w / (2.5066 * math.sqrt(sx * sy))).astype(np.float32)
    density = (g[1] * w) @ g[0].T  # (y, x); ~1 on a stroke centreline
    img = np.tanh(density * np.float32(2.5 + 3.5 * u[29]))
    # ink intensity and mild multiplicative + additive noise from a random crop of the noise texture
    oy, ox = int(u[33] * (256 - size)), int(u[34] * (256 - size))
    tex = _NOISE[oy : oy + size, ox : ox + size]
    a_mul, a_add = 0.1 * u[31], 0.03 * u[32]
    img *= (1.0 - a_mul - a_add) * (0.92 + 0.08 * u[30]) + a_mul * tex
    img += a_add * _NOISE[ox : ox + size, oy : oy + size]
    return img


def digit_sample(seed: int, split: str, index: int, size: int = IMAGE_SIZE) -> tuple[np.ndarray, int]:
    """Sample `index` of a split: label index % 10 (exactly balanced), image from its own random stream."""
    label = index % 10
    return render_digit(sample_rng(seed, split, index), label, size), label
