"""The five object classes: random `ObjectSpec`s, their signed distances and how they are drawn.

Every shape is a signed distance (pixels, negative inside) evaluated on the pixel centres of its own
bounding square only; polygons are stacks of half-planes (one broadcast op), the star is folded into one
36-degree sector. A pixel belongs to a shape when its centre is inside (distance <= 0): `object_mask`.
Paint is anti-aliased *inside* that mask only: opacity = clip(0.5 - distance, 0.5, 1) on mask pixels, 0
elsewhere. So no object paints a pixel outside its own mask, and every pixel is at least half the colour
of the layer the class map names for it (an object under the top one shows through only in the top
one's half-pixel rim).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from cvnets.data.synthetic.config import NUM_CLASSES, SceneConfig
from cvnets.data.synthetic.textures import Texture, _hsv, _paint, random_texture

STAR_INNER_RATIO = 0.45  # inner / outer radius of the 5-point star
_OBJ_KINDS = ("noise", "linear", "stripes", "checker")
_OBJ_CUM = (0.35, 0.6, 0.8, 1.0)


@dataclass(frozen=True, eq=False)
class ObjectSpec:
    """Everything needed to draw one object; move it with `dataclasses.replace(spec, center=(x, y))`."""

    class_index: int  # 1..5, see CLASS_NAMES
    center: tuple[float, float]  # (x, y) in pixels (pixel centres are integer coordinates)
    radius: float  # circumscribed radius in pixels (half the extent)
    aspect: float  # (0, 1]: squash of the shape along its local second axis
    angle: float  # rotation in radians
    param: float = 0.0  # star: inner/outer radius ratio; cross: arm half-width / half-length; 0 = default
    color: np.ndarray = field(default_factory=lambda: np.full(3, 0.5, np.float32))  # float32 (3,)
    texture: Texture | None = None  # in the object's frame (origin at its centre); None = flat `color`
    shading: tuple[float, float] = (0.0, 0.0)  # brightness slope (x, y) per radius: mild directional light


_ASPECT = {1: (0.6, 1.0), 2: (0.65, 1.0), 3: (0.5, 1.0), 4: (0.85, 1.0), 5: (0.8, 1.0)}
_DEFAULT_PARAM = {4: STAR_INNER_RATIO, 5: 0.3}


def random_object(
    rng: np.random.Generator,
    cfg: SceneConfig = SceneConfig(),
    class_index: int | None = None,
    background: np.ndarray | None = None,
    others: Sequence[ObjectSpec] = (),
) -> ObjectSpec:
    """A random object (class uniform unless given), centred at least 0.75 radius inside the frame and
    overlapping the `others` (already placed) at most as cfg.max_overlap says.

    With `background` (H, W, 3) its colour is chosen to stand out from the background under it; it also
    avoids the colours of overlapping `others`, so touching objects stay separable.
    """
    h, w = cfg.size
    if class_index is not None and not 1 <= class_index < NUM_CLASSES:
        raise ValueError(f"class_index must be in [1, {NUM_CLASSES - 1}], got {class_index!r}")
    u = rng.random(10).tolist()
    if class_index is None:
        class_index = min(1 + int(u[9] * (NUM_CLASSES - 1)), NUM_CLASSES - 1)
    radius = 0.5 * min(h, w) * (cfg.min_scale + (cfg.max_scale - cfg.min_scale) * u[0])
    center = _place(rng, cfg, radius, others)
    lo, hi = _ASPECT[class_index]
    aspect = lo + (hi - lo) * u[3]
    angle = 2.0 * math.pi * u[4]
    param = {4: STAR_INNER_RATIO + 0.06 * (u[5] - 0.5), 5: 0.27 + 0.08 * u[5]}.get(class_index, 0.0)
    shading = (0.3 * (u[6] - 0.5), 0.3 * (u[7] - 0.5))
    color = _pick_color(rng, cfg, center, radius, background, others)
    texture = None
    if u[8] < 0.6 * cfg.texture_strength:
        kind = _OBJ_KINDS[bisect.bisect(_OBJ_CUM, rng.random())]
        other = _hsv(rng, 1, (0.2, 1.0), (0.2, 1.0))[0]
        mix = rng.uniform(0.2, 0.5) * cfg.texture_strength
        cols = np.stack([color, color + (other - color) * np.float32(mix)])
        ext = (-radius - 2.0, -radius - 2.0, radius + 2.0, radius + 2.0)
        texture = random_texture(rng, kind, ext, cols, octaves=2)
    return ObjectSpec(class_index, center, radius, aspect, angle, param, color, texture, shading)


def _place(rng: np.random.Generator, cfg: SceneConfig, radius: float, others: Sequence[ObjectSpec]):
    """A centre at least 0.75 radius inside the frame whose disc overlaps the others' at most as deep as
    cfg.max_overlap allows; the least overlapping of 8 candidates if none does."""
    h, w = cfg.size
    m = 0.75 * radius
    u = rng.random(16).tolist()
    best, best_excess = (0.0, 0.0), math.inf
    for k in range(8):
        cx, cy = m + (w - 2 * m) * u[2 * k], m + (h - 2 * m) * u[2 * k + 1]
        excess = 0.0
        for o in others:
            depth = radius + o.radius - math.hypot(cx - o.center[0], cy - o.center[1])
            excess = max(excess, depth - cfg.max_overlap * 2.0 * min(radius, o.radius))
        if excess <= 0.0:
            return cx, cy
        if excess < best_excess:
            best, best_excess = (cx, cy), excess
    return best


def _pick_color(rng, cfg, center, radius, background, others) -> np.ndarray:
    """The best of 12 random colours: fewest background pixels under the object within 0.25 of it, and
    not within 0.3 of an overlapping object's colour."""
    cands = _hsv(rng, 12, (0.2, 1.0), (0.2, 1.0))
    if background is None:
        return cands[0]
    h, w = cfg.size
    cx, cy = center
    r = max(radius * 0.8, 1.0)
    y0, y1 = max(0, int(cy - r)), min(h, int(cy + r) + 1)
    x0, x1 = max(0, int(cx - r)), min(w, int(cx + r) + 1)
    step = max(1, int(r / 5))
    under = np.moveaxis(background, 2, 0)[:, y0:y1:step, x0:x1:step].reshape(3, -1).T
    cn = (cands * cands).sum(1)
    d2 = ((under * under).sum(1)[None, :] + cn[:, None]) - 2.0 * (cands @ under.T)
    score = (d2 < 0.25**2).mean(1)
    near = [o.color for o in others if math.hypot(o.center[0] - cx, o.center[1] - cy) < o.radius + radius]
    if near:
        oc = np.stack(near)
        d2o = ((oc * oc).sum(1)[None, :] + cn[:, None]) - 2.0 * (cands @ oc.T)
        score += d2o.min(1) < 0.3**2
    return cands[int(np.argmin(score))]


def _half_planes(spec: ObjectSpec) -> tuple[np.ndarray, np.ndarray, int]:
    """Pixel-frame half-planes (normals (k, 2), offsets (k,)) of a polygonal class, and how many make up
    each convex piece."""
    r, a, k = spec.radius, spec.aspect, spec.class_index
    if k == 2:  # triangle pointing along the local +v axis, squashed along u
        verts = _TRIANGLE * np.array([a * r, r])
        edges = np.roll(verts, -1, 0) - verts
        nrm = np.stack([edges[:, 1], -edges[:, 0]], 1)
        nrm /= np.sqrt((nrm * nrm).sum(1, keepdims=True))
        off = (nrm * verts).sum(1)
        per = 3
    else:
        if k == 3:  # rectangle with half sides proportional to (1, aspect)
            scale = r / math.hypot(1.0, a)
            off = np.array([1.0, 1.0, a, a]) * scale
        else:  # cross: two bars, arm half-width `param`, vertical arm length `aspect`
            q = spec.param or _DEFAULT_PARAM[5]
            scale = r / math.hypot(1.0, q)
            off = np.array([1.0, 1.0, q, q, q, q, a, a]) * scale
        nrm = _BOX_NORMALS[: len(off)]
        per = 4
    c, s = math.cos(spec.angle), math.sin(spec.angle)
    nrm = nrm @ np.array([[c, s], [-s, c]])  # local (u, v) normals -> pixel frame
    return nrm.astype(np.float32), off.astype(np.float32), per


_ang = np.array([0.5, 0.5 + 2.0 / 3.0, 0.5 + 4.0 / 3.0]) * math.pi
_TRIANGLE = np.stack([np.cos(_ang), np.sin(_ang)], 1)  # unit equilateral triangle, counter-clockwise
_BOX_NORMALS = np.tile(np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]), (2, 1))


def _signed_distance(spec: ObjectSpec, dx: np.ndarray, dy: np.ndarray) -> np.ndarray:
    """Approximate signed distance (pixels, < 0 inside), float32 (len(dy), len(dx)); exact on the edges."""
    k = spec.class_index
    c, s = math.cos(spec.angle), math.sin(spec.angle)
    if k == 1:  # ellipse, semi-axes r and r * aspect; distance ~ k0 (k0 - 1) / k1
        ia, ib = 1.0 / spec.radius, 1.0 / (spec.radius * spec.aspect)
        u = ((c * ia) * dx)[None, :] + ((s * ia) * dy)[:, None]
        v = ((-s * ib) * dx)[None, :] + ((c * ib) * dy)[:, None]
        k0 = np.sqrt(u * u + v * v)
        u *= ia
        v *= ib
        k1 = np.sqrt(u * u + v * v)
        k1 += 1e-6
        sd = k0 - 1.0
        sd *= k0
        sd /= k1
        return sd
    if k == 4:  # star: fold the angle into [0, 36 deg] around a tip, then one edge line
        ib = 1.0 / spec.aspect
        u = (c * dx)[None, :] + (s * dy)[:, None]
        v = ((-s * ib) * dx)[None, :] + ((c * ib) * dy)[:, None]
        rad = np.hypot(u, v)
        sector = math.pi / 5.0
        ang = np.arctan2(v, u)
        ang += sector
        np.mod(ang, 2.0 * sector, out=ang)
        ang -= sector
        np.abs(ang, out=ang)
        r, ri = spec.radius, spec.radius * (spec.param or _DEFAULT_PARAM[4])
        ex, ey = ri * math.cos(sector) - r, ri * math.sin(sector)  # tip -> inner vertex
        n = math.hypot(ex, ey)
        nx, ny = ey / n, -ex / n  # outward normal of that edge
        sd = np.cos(ang)
        sd *= nx
        sd += ny * np.sin(ang)
        sd *= rad
        sd -= nx * r
        return sd
    nrm, off, per = _half_planes(spec)
    sd = (nrm[:, 0:1] * dx)[:, None, :] + (nrm[:, 1:2] * dy - off[:, None])[:, :, None]  # (k, h, w)
    if per == len(off):
        return sd.max(0)
    return sd.reshape(-1, per, len(dy), len(dx)).max(1).min(0)  # union of convex pieces


def _square(spec: ObjectSpec, size: tuple[int, int]):
    """The object's bounding square clipped to the frame size (H, W): (y0, y1, x0, x1, dx, dy) with dx, dy
    the float32 pixel-centre offsets from its centre along x and y; None when it is outside the frame."""
    h, w = size
    cx, cy = spec.center
    r = spec.radius
    x0, x1 = max(0, math.floor(cx - r - 1.0)), min(w, math.ceil(cx + r + 2.0))
    y0, y1 = max(0, math.floor(cy - r - 1.0)), min(h, math.ceil(cy + r + 2.0))
    if x0 >= x1 or y0 >= y1:
        return None
    dx = np.arange(x0, x1, dtype=np.float32) - np.float32(cx)
    dy = np.arange(y0, y1, dtype=np.float32) - np.float32(cy)
    return y0, y1, x0, x1, dx, dy


def object_mask(spec: ObjectSpec, size: tuple[int, int]) -> np.ndarray:
    """bool (H, W) mask of the pixel centres the object covers (signed distance <= 0), as `_draw` paints
    it before any occlusion; evaluated on its bounding square only."""
    return mark(spec, np.zeros(size, bool))


def mark(spec: ObjectSpec, mask: np.ndarray) -> np.ndarray:
    """`mask` (bool (H, W)) with the pixels of `object_mask` set too, in place; returns it."""
    frame = _square(spec, mask.shape)
    if frame is not None:
        y0, y1, x0, x1, dx, dy = frame
        mask[y0:y1, x0:x1] |= _signed_distance(spec, dx, dy) <= 0.0
    return mask


def _draw(
    img: np.ndarray, ids: np.ndarray, classes: np.ndarray, label: int, spec: ObjectSpec
) -> tuple[int, int, int, int] | None:
    """Paint one object into img (3, H, W) in place; write `label` into ids and its class into classes
    where it covers pixel centres. Opacity is anti-aliased only inside that mask: clip(0.5 - sd, 0.5, 1).
    Returns the region (y0, y1, x0, x1) it may cover, None when that is outside the frame."""
    frame = _square(spec, ids.shape)
    if frame is None:
        return None
    y0, y1, x0, x1, dx, dy = frame
    r = spec.radius
    sd = _signed_distance(spec, dx, dy)
    mask = sd <= 0.0
    alpha = np.minimum(0.5 - sd, 1.0)
    alpha *= mask
    gx, gy = spec.shading
    shade = ((gx / r) * dx + 1.0)[None, :] + ((gy / r) * dy)[:, None]
    if spec.texture is None:
        col = shade[None] * np.asarray(spec.color, np.float32)[:, None, None]
    else:
        col = _paint(spec.texture, dx, dy)
        col *= shade
    reg = img[:, y0:y1, x0:x1]
    col -= reg
    col *= alpha
    reg += col
    np.copyto(ids[y0:y1, x0:x1], label, where=mask)
    np.copyto(classes[y0:y1, x0:x1], spec.class_index, where=mask)
    return y0, y1, x0, x1
