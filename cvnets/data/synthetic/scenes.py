"""Procedural RGB shape scenes: textured backgrounds, five classes of occluding shapes, lighting and noise.

Shared by segmentation (class map), detection (boxes from the visible masks) and background subtraction
(objects moving over one static background). The pieces compose:

    bg = random_background(rng, cfg)                      # float32 (H, W, 3), lighting-free
    specs = []
    for _ in range(n):                                    # ObjectSpec: class, geometry, appearance
        specs.append(random_object(rng, cfg, background=bg, others=specs))
    scene = compose(bg, specs, cfg, rng)                  # paint in list order, light, add noise

which is `render_scene`; a video is `compose` again per frame with specs moved by
`dataclasses.replace(spec, center=(x, y))` and one fixed `Lighting` (see `random_lighting`).

Rendering. Every shape is a signed distance (pixels, negative inside) evaluated on the pixel centres of
its own bounding square only; polygons are stacks of half-planes (one broadcast op), the star is folded
into one 36-degree sector. A pixel belongs to a shape when its centre is inside (distance <= 0). Paint is
anti-aliased *inside* that mask only: opacity = clip(0.5 - distance, 0.5, 1) on mask pixels, 0 elsewhere.
So no object paints a pixel outside its own mask, and every pixel is at least half the colour of the
layer the class map names for it (an object under the top one shows through only in the top one's
half-pixel rim). Objects are painted bottom to top; the instance map keeps the top-most mask per pixel,
and masks, boxes and the class map all come from it, so occluded parts are never labelled and a fully
occluded object is dropped.

Speed: ~1.4 ms per default 128x128 scene on one core. Only pure numpy, and few calls: textures are outer
products or separable value noise (all octaves in one product), pixel noise is a random crop of a fixed
Gaussian bank, images are channel-first inside.
"""

from __future__ import annotations

import bisect
import colorsys
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from cvnets.data.synthetic import sample_rng

CLASS_NAMES: tuple[str, ...] = ("background", "circle", "triangle", "rectangle", "star", "cross")
PALETTE: tuple[tuple[int, int, int], ...] = (
    (0, 0, 0),
    (230, 25, 75),
    (60, 180, 75),
    (255, 225, 25),
    (0, 130, 200),
    (245, 130, 48),
)
NUM_CLASSES = len(CLASS_NAMES)

STAR_INNER_RATIO = 0.45  # inner / outer radius of the 5-point star
_MAX_OBJECTS = 64
_BANK_SIZE = 512  # side of the fixed pixel-noise bank; larger images draw fresh noise (slower)


@dataclass(frozen=True)
class SceneConfig:
    """Difficulty knobs of a scene. Sizes are fractions of min(H, W); strengths are in [0, 1]."""

    size: tuple[int, int] = (128, 128)  # (H, W)
    min_objects: int = 1
    max_objects: int = 5
    min_scale: float = 0.2  # object extent (circumscribed diameter) as a fraction of min(H, W)
    max_scale: float = 0.5
    texture_strength: float = 1.0  # 0 = flat backgrounds/objects, 1 = full textures
    clutter: float = 0.5  # background busyness: octaves, blended layers, soft distractor blobs (class 0)
    lighting: float = 0.3  # strength of the global lighting change
    noise: float = 0.02  # pixel noise std
    max_overlap: float = 0.5  # how deep two objects' circumscribed discs may overlap, as a fraction of the
    # smaller one's diameter (0 = never touch, 1 = anywhere); best of 8 tries when the scene is crowded

    def __post_init__(self) -> None:
        size = tuple(self.size)
        if len(size) != 2 or not all(isinstance(s, int | np.integer) and 16 <= s <= 4096 for s in size):
            raise ValueError(f"size must be (H, W) with integers in [16, 4096], got {self.size!r}")
        object.__setattr__(self, "size", (int(size[0]), int(size[1])))
        for name in ("min_objects", "max_objects"):
            v = getattr(self, name)
            if not isinstance(v, int | np.integer) or not 0 <= v <= _MAX_OBJECTS:
                raise ValueError(f"{name} must be an integer in [0, {_MAX_OBJECTS}], got {v!r}")
        if self.min_objects > self.max_objects:
            raise ValueError(
                f"min_objects must be <= max_objects, got min_objects={self.min_objects}, "
                f"max_objects={self.max_objects}"
            )
        for name in ("min_scale", "max_scale"):
            v = getattr(self, name)
            if not 0.0 < v <= 1.0:
                raise ValueError(f"{name} must be in (0, 1], got {v!r}")
        if self.min_scale > self.max_scale:
            raise ValueError(
                f"min_scale must be <= max_scale, got min_scale={self.min_scale}, max_scale={self.max_scale}"
            )
        for name in ("texture_strength", "clutter", "lighting", "noise", "max_overlap"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {v!r}")


@dataclass
class SceneObject:
    """One visible object of a rendered scene."""

    class_index: int  # 1..5
    mask: np.ndarray  # bool (H, W), visible pixels after occlusion
    box: tuple[float, float, float, float]  # x0, y0, x1, y1 in pixels, tight around mask (x1/y1 exclusive)


@dataclass
class Scene:
    """A rendered scene. `objects` are the visible ones, bottom to top (painter's order)."""

    image: np.ndarray  # float32 (H, W, 3) in [0, 1]
    class_map: np.ndarray  # uint8 (H, W), 0 = background
    objects: list[SceneObject]
    background: np.ndarray  # float32 (H, W, 3): the background alone with the same lighting, noise-free


# ----------------------------------------------------------------------------------------------- textures
# Internally images are channel-first (3, H, W): broadcasting a (H, W) alpha or pattern over a leading
# channel axis is several times faster in numpy than over a trailing axis of 3.


@dataclass(frozen=True, eq=False)
class Texture:
    """A colour field: a scalar pattern t in [0, 1] (per `kind`) blends colors[0] -> colors[1].

    Evaluated in its own frame (pixels): the image for backgrounds, the object's centre for objects, so an
    object's texture moves with it. `params` and `arrays` are kind-specific (see `random_texture`).
    """

    kind: str  # "flat" | "noise" | "linear" | "radial" | "stripes" | "checker"
    colors: np.ndarray  # float32 (2, 3)
    params: tuple[float, ...] = ()
    arrays: tuple[np.ndarray, ...] = ()  # noise: block-diagonal lattice, 1/cell, row/col sizes and offsets


def _lerp_matrix(coord: np.ndarray, origin: float, inv_cell, size, base, total: int) -> np.ndarray:
    """(n, total) smoothstep interpolation weights of coordinates into the lattice nodes of all octaves."""
    t = (coord - np.float32(origin))[None, :] * inv_cell[:, None]  # (octaves, n) lattice positions
    _clip(t, 0.0, size[:, None])
    i = t.astype(np.intp)
    f = t - i
    f = f * f * (3.0 - 2.0 * f)
    i += base[:, None]
    w = np.zeros((len(coord), total), np.float32)
    r = np.arange(len(coord))[None, :]
    w[r, i] = 1.0 - f
    w[r, i + 1] = f
    return w


def _clip(a: np.ndarray, lo, hi) -> np.ndarray:
    """In-place clip with plain ufuncs (np.clip's Python wrapper costs more than the work on small arrays)."""
    np.maximum(a, lo, out=a)
    return np.minimum(a, hi, out=a)


def _matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a @ b in row blocks small enough that OpenBLAS runs each on one thread: it threads larger small
    products, which then run several times slower (far worse when the cores are busy, as in training)."""
    m, k = a.shape
    rows = max(1, _GEMM_BLOCK // max(1, k * b.shape[1]))
    if rows >= m:
        return a @ b
    nb = -(-m // rows)
    if nb * rows != m:
        a = np.concatenate([a, np.zeros((nb * rows - m, k), a.dtype)])
    return (a.reshape(nb, rows, k) @ b).reshape(nb * rows, -1)[:m]


_GEMM_BLOCK = 200_000  # multiply-adds per block; OpenBLAS threaded 128x44 @ 44x128 here, not 128x30 @ 30x128


def _field(tex: Texture, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """The texture's scalar pattern in [0, 1], float32 (len(ys), len(xs)), at frame coordinates xs, ys."""
    p = tex.params
    if tex.kind == "noise":  # value noise, all octaves in one product with a block-diagonal lattice
        lat, inv_cell, rows, row0, cols, col0 = tex.arrays
        t = _matmul(_lerp_matrix(ys, p[1], inv_cell, rows, row0, lat.shape[0]), lat)
        t = _matmul(t, _lerp_matrix(xs, p[0], inv_cell, cols, col0, lat.shape[1]).T)
        t += 0.5
    elif tex.kind == "linear":  # params: direction / span (x, y), offset / span
        t = (p[0] * xs)[None, :] + (p[1] * ys + (0.5 - p[2]))[:, None]
    elif tex.kind == "radial":  # params: centre x, y, 1 / radius
        t = ((xs - p[0]) * p[2]) ** 2 + (((ys - p[1]) * p[2]) ** 2)[:, None]
        np.sqrt(t, out=t)
    elif tex.kind == "stripes":  # params: wave vector kx, ky, phase, sharpness; sin(a + b) as outer products
        a, b = p[0] * xs + p[2], p[1] * ys
        t = np.cos(b)[:, None] * np.sin(a) + np.sin(b)[:, None] * np.cos(a)
        t *= 0.5 * p[3]
        t += 0.5
    elif tex.kind == "checker":  # params: two wave vectors (k1x, k1y, k2x, k2y), two phases, sharpness
        a1, b1 = p[0] * xs + p[4], p[1] * ys
        a2, b2 = p[2] * xs + p[5], p[3] * ys
        t = np.cos(b1)[:, None] * np.sin(a1) + np.sin(b1)[:, None] * np.cos(a1)
        t *= np.cos(b2)[:, None] * np.sin(a2) + np.sin(b2)[:, None] * np.cos(a2)
        t *= 0.5 * p[6]
        t += 0.5
    else:
        raise ValueError(f"unknown texture kind {tex.kind!r}")
    return _clip(t, 0.0, 1.0)


def _paint(tex: Texture, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """The texture's colours, float32 channel-first (3, len(ys), len(xs))."""
    c0 = tex.colors[0][:, None, None]
    if tex.kind == "flat":
        return np.broadcast_to(c0, (3, len(ys), len(xs))).copy()
    out = _field(tex, xs, ys)[None] * (tex.colors[1] - tex.colors[0])[:, None, None]
    out += c0
    return out


def _hsv(rng: np.random.Generator, n: int, sat: tuple[float, float], val: tuple[float, float]) -> np.ndarray:
    """n random colours, float32 (n, 3), uniform hue, saturation and value in the given ranges."""
    u = rng.random(3 * n).tolist()
    ds, dv = sat[1] - sat[0], val[1] - val[0]
    return np.array(
        [
            colorsys.hsv_to_rgb(h, sat[0] + ds * s, val[0] + dv * v)
            for h, s, v in zip(*[iter(u)] * 3, strict=True)
        ],
        np.float32,
    )


def random_texture(
    rng: np.random.Generator,
    kind: str,
    extent: tuple[float, float, float, float],
    colors: np.ndarray,
    octaves: int = 3,
) -> Texture:
    """A random `kind` pattern over extent (x0, y0, x1, y1) of its frame, blending colors (2, 3).

    Feature sizes scale with the extent: noise cells 0.2-0.6 of its shorter side (halving per octave),
    stripe/checker periods 0.12-0.4, gradients spanning about the whole extent.
    """
    x0, y0, x1, y1 = extent
    side = min(x1 - x0, y1 - y0)
    colors = np.asarray(colors, np.float32)
    if kind == "flat":
        return Texture(kind, colors)
    u = rng.random(5).tolist()
    if kind == "noise":
        cell = side * (0.2 + 0.4 * u[0])
        ox, oy = x0 - cell * u[1], y0 - cell * u[2]
        amps = [0.55**o for o in range(octaves)]
        gain = (2.0 + 1.2 * u[3]) / sum(amps)  # contrast: the centred sum spans roughly [-0.5, 0.5]
        cells = [cell / 2.0**o for o in range(octaves)]
        rows = [int((y1 - oy) / c) + 3 for c in cells]
        cols = [int((x1 - ox) / c) + 3 for c in cells]
        lat = np.zeros((sum(rows), sum(cols)), np.float32)
        vals = rng.random(sum(r * c for r, c in zip(rows, cols, strict=True)), dtype=np.float32)
        vals -= 0.5
        r0 = c0 = n0 = 0
        for o in range(octaves):
            n = rows[o] * cols[o]
            np.multiply(
                vals[n0 : n0 + n].reshape(rows[o], cols[o]),
                amps[o] * gain,
                out=lat[r0 : r0 + rows[o], c0 : c0 + cols[o]],
            )
            r0, c0, n0 = r0 + rows[o], c0 + cols[o], n0 + n
        f32, ip = np.float32, np.intp
        arrays = (
            lat,
            np.array([1.0 / c for c in cells], f32),
            np.array(rows, f32) - 1.001,
            np.cumsum([0, *rows[:-1]], dtype=ip),
            np.array(cols, f32) - 1.001,
            np.cumsum([0, *cols[:-1]], dtype=ip),
        )
        return Texture(kind, colors, (ox, oy), arrays)
    theta = 2.0 * math.pi * u[0]
    c, s = math.cos(theta), math.sin(theta)
    if kind == "linear":
        span = math.hypot(x1 - x0, y1 - y0) * (0.6 + 0.8 * u[1])
        mid = (c * (x0 + x1) + s * (y0 + y1)) / 2.0
        return Texture(kind, colors, (c / span, s / span, mid / span))
    if kind == "radial":
        cx, cy = x0 + (x1 - x0) * u[1], y0 + (y1 - y0) * u[2]
        return Texture(kind, colors, (cx, cy, 1.0 / (side * (0.4 + 0.8 * u[3]))))
    k = 2.0 * math.pi / (side * (0.12 + 0.28 * u[1]))
    sharp = 1.0 + u[2]
    if kind == "stripes":
        return Texture(kind, colors, (k * c, k * s, 2.0 * math.pi * u[3], sharp))
    if kind == "checker":
        return Texture(
            kind, colors, (k * c, k * s, -k * s, k * c, 2.0 * math.pi * u[3], 2.0 * math.pi * u[4], sharp)
        )
    raise ValueError(f"unknown texture kind {kind!r}")


_BG_KINDS = ("noise", "linear", "radial", "stripes", "checker")
_BG_CUM = (0.35, 0.5, 0.6, 0.8, 1.0)
_OBJ_KINDS = ("noise", "linear", "stripes", "checker")
_OBJ_CUM = (0.35, 0.6, 0.8, 1.0)


def _bg_texture(rng: np.random.Generator, cfg: SceneConfig, extent: tuple[float, float, float, float]):
    """A random background layer texture; texture_strength scales its colour contrast."""
    kind = _BG_KINDS[bisect.bisect(_BG_CUM, rng.random())]
    cols = _hsv(rng, 2, (0.0, 0.8), (0.15, 0.95))
    cols[1] = cols[0] + (cols[1] - cols[0]) * cfg.texture_strength
    return random_texture(rng, kind, extent, cols, octaves=1 + round(3 * cfg.clutter * rng.random()))


def _background_chw(rng: np.random.Generator, cfg: SceneConfig) -> np.ndarray:
    """random_background, channel-first (3, H, W)."""
    h, w = cfg.size
    xs, ys = np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32)
    extent = (0.0, 0.0, float(w), float(h))
    img = _paint(_bg_texture(rng, cfg, extent), xs, ys)
    for _ in range(int(rng.random() < 0.3 + 0.6 * cfg.clutter) + int(rng.random() < 0.6 * cfg.clutter)):
        layer = _paint(_bg_texture(rng, cfg, extent), xs, ys)
        matte = random_texture(rng, "noise", extent, np.zeros((2, 3), np.float32), octaves=2)
        alpha = _field(matte, xs, ys)
        alpha *= cfg.texture_strength
        layer -= img
        layer *= alpha
        img += layer
    for _ in range(rng.poisson(3.0 * cfg.clutter)):
        _blob(rng, img, cfg)
    return img


def random_background(rng: np.random.Generator, cfg: SceneConfig = SceneConfig()) -> np.ndarray:
    """A lighting-free background, float32 (H, W, 3): a random texture, blends of more, soft blobs.

    `clutter` adds noise octaves, blended layers and soft-edged distractor blobs (they are background);
    `texture_strength` 0 makes it one flat colour plus the blobs.
    """
    img = _background_chw(rng, cfg)
    return np.stack((img[0], img[1], img[2]), axis=2)


def _blob(rng: np.random.Generator, img: np.ndarray, cfg: SceneConfig) -> None:
    """Paint one distractor blob (class 0) in place: a lumpy, soft-edged, translucent splotch.

    Four Gaussians of different sizes scattered over about its radius, thresholded softly: the outline is
    irregular and the edge ramps over a few pixels, so it never reads as a crisp geometric shape.
    """
    h, w = cfg.size
    u = rng.random(16).tolist()
    r = min(h, w) * (0.04 + 0.08 * u[0])
    cx, cy = u[1] * w, u[2] * h
    opacity = 0.3 + 0.45 * u[3]
    col = _hsv(rng, 1, (0.0, 0.9), (0.1, 1.0))[0][:, None, None]
    x0, x1 = max(0, int(cx - 2.0 * r)), min(w, int(cx + 2.0 * r) + 1)
    y0, y1 = max(0, int(cy - 2.0 * r)), min(h, int(cy + 2.0 * r) + 1)
    if x0 >= x1 or y0 >= y1:
        return
    xs = np.arange(x0, x1, dtype=np.float32)
    ys = np.arange(y0, y1, dtype=np.float32)
    a = None
    for j in range(4):
        bx, by = cx + (u[4 + 3 * j] - 0.5) * 1.6 * r, cy + (u[5 + 3 * j] - 0.5) * 1.6 * r
        k = -1.0 / (r * (0.3 + 0.5 * u[6 + 3 * j])) ** 2
        g = np.exp(k * (ys - by) ** 2)[:, None] * np.exp(k * (xs - bx) ** 2)
        a = g if a is None else a + g
    a -= 0.3
    a *= 1.5
    _clip(a, 0.0, 1.0)
    a *= a * (3.0 - 2.0 * a) * opacity
    reg = img[:, y0:y1, x0:x1]
    reg += a * (col - reg)


# ------------------------------------------------------------------------------------------------ objects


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


def _draw(
    img: np.ndarray, ids: np.ndarray, classes: np.ndarray, label: int, spec: ObjectSpec
) -> tuple[int, int, int, int] | None:
    """Paint one object into img (3, H, W) in place; write `label` into ids and its class into classes
    where it covers pixel centres. Opacity is anti-aliased only inside that mask: clip(0.5 - sd, 0.5, 1).
    Returns the region (y0, y1, x0, x1) it may cover, None when that is outside the frame."""
    h, w = ids.shape
    cx, cy = spec.center
    r = spec.radius
    x0, x1 = max(0, math.floor(cx - r - 1.0)), min(w, math.ceil(cx + r + 2.0))
    y0, y1 = max(0, math.floor(cy - r - 1.0)), min(h, math.ceil(cy + r + 2.0))
    if x0 >= x1 or y0 >= y1:
        return None
    dx = np.arange(x0, x1, dtype=np.float32) - np.float32(cx)
    dy = np.arange(y0, y1, dtype=np.float32) - np.float32(cy)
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


# ----------------------------------------------------------------------------------- lighting and compose


@dataclass(frozen=True)
class Lighting:
    """A global lighting change: out = ((x - 0.5) * contrast + 0.5 + brightness) * gain * illumination.

    illumination = 1 + gradient . (x / W - 0.5, y / H - 0.5), a smooth linear ramp.
    """

    brightness: float = 0.0
    contrast: float = 1.0
    gain: tuple[float, float, float] = (1.0, 1.0, 1.0)
    gradient: tuple[float, float] = (0.0, 0.0)


def random_lighting(rng: np.random.Generator, cfg: SceneConfig = SceneConfig()) -> Lighting:
    """A random lighting change of strength cfg.lighting (0 = identity)."""
    s = cfg.lighting
    u = rng.random(7).tolist()
    theta = 2.0 * math.pi * u[5]
    g = 0.8 * s * u[6]
    return Lighting(
        brightness=(u[0] - 0.5) * 0.3 * s,
        contrast=1.0 + (u[1] - 0.6) * 0.7 * s,
        gain=(1.0 + (u[2] - 0.5) * 0.3 * s, 1.0 + (u[3] - 0.5) * 0.3 * s, 1.0 + (u[4] - 0.5) * 0.3 * s),
        gradient=(g * math.cos(theta), g * math.sin(theta)),
    )


def _light(img: np.ndarray, light: Lighting, out: np.ndarray | None = None) -> np.ndarray:
    """Apply the lighting to a (3, H, W) image *in place* (the last step may write to `out`), unclipped.

    ((x - 0.5) * contrast + 0.5 + brightness) * gain * illumination = (x * scale + offset) * illumination.
    """
    h, w = img.shape[1:]
    gain = np.asarray(light.gain, np.float32)
    img *= (light.contrast * gain)[:, None, None]
    offset = ((0.5 * (1.0 - light.contrast) + light.brightness) * gain)[:, None, None]
    gx, gy = light.gradient
    if not (gx or gy):
        return np.add(img, offset, out=img if out is None else out)
    img += offset
    illum = ((gx / w) * np.arange(w, dtype=np.float32) + (1.0 - 0.5 * gx - 0.5 * gy))[None, :] + (
        (gy / h) * np.arange(h, dtype=np.float32)
    )[:, None]
    return np.multiply(img, illum, out=img if out is None else out)


def apply_lighting(img: np.ndarray, light: Lighting) -> np.ndarray:
    """A new float32 (H, W, 3) image with the lighting applied to img (H, W, 3), clipped to [0, 1]."""
    out = np.empty(img.shape, np.float32)
    _light(np.array(np.moveaxis(img, 2, 0), np.float32, order="C"), light, out=np.moveaxis(out, 2, 0))
    return np.clip(out, 0.0, 1.0, out=out)


@functools.cache
def _noise_bank() -> np.ndarray:
    """A fixed standard-normal bank (3, 512, 512), the same in every process; noise is a crop of it."""
    return np.random.default_rng(0x5CE7E).standard_normal((3, _BANK_SIZE, _BANK_SIZE), dtype=np.float32)


def compose(
    background: np.ndarray,
    objects: Sequence[ObjectSpec],
    cfg: SceneConfig,
    rng: np.random.Generator,
    lighting: Lighting | None = None,
) -> Scene:
    """Paint `objects` (bottom to top) over a lighting-free `background` (H, W, 3), light it, add noise.

    Lighting is drawn from `rng` unless given (pass the same Lighting for a static camera); the pixel noise
    is always drawn from `rng`. `Scene.background` gets the same lighting and no noise. Objects fully
    occluded or outside the frame are left out of `Scene.objects`.
    """
    h, w = cfg.size
    if background.shape != (h, w, 3):
        raise ValueError(f"background must have shape {(h, w, 3)} (cfg.size + RGB), got {background.shape}")
    bg = np.array(np.moveaxis(background, 2, 0), np.float32, order="C")  # a copy: lit in place
    return _compose_chw(bg, objects, cfg, rng, lighting)


def _compose_chw(bg, objects, cfg, rng, lighting) -> Scene:
    """compose() on a channel-first background that it may overwrite; outputs are written channel-last
    through transposed views (a transpose for free)."""
    h, w = cfg.size
    img = bg.copy()
    ids = np.zeros((h, w), np.uint8 if len(objects) < 255 else np.uint16)
    class_map = np.zeros((h, w), np.uint8)
    regions = [_draw(img, ids, class_map, i + 1, spec) for i, spec in enumerate(objects)]
    light = random_lighting(rng, cfg) if lighting is None else lighting
    image = np.empty((h, w, 3), np.float32)
    if cfg.noise > 0:
        _light(img, light)
        if h <= _BANK_SIZE and w <= _BANK_SIZE:
            u = rng.random(2).tolist()
            oy, ox = int(u[0] * (_BANK_SIZE - h + 1)), int(u[1] * (_BANK_SIZE - w + 1))
            noise = _noise_bank()[:, oy : oy + h, ox : ox + w] * np.float32(cfg.noise)
        else:
            noise = rng.standard_normal((3, h, w), dtype=np.float32) * np.float32(cfg.noise)
        np.add(img, noise, out=image.transpose(2, 0, 1))
    else:
        _light(img, light, out=image.transpose(2, 0, 1))
    np.clip(image, 0.0, 1.0, out=image)
    background = np.empty((h, w, 3), np.float32)
    _light(bg, light, out=background.transpose(2, 0, 1))  # bg is ours (a copy made by the caller)
    np.clip(background, 0.0, 1.0, out=background)

    visible = []
    for i, (spec, reg) in enumerate(zip(objects, regions, strict=True)):
        if reg is None:
            continue
        y0, y1, x0, x1 = reg
        sub = ids[y0:y1, x0:x1] == i + 1
        rows = np.flatnonzero(sub.any(1))
        if len(rows):  # else fully occluded
            cols = np.flatnonzero(sub.any(0))
            mask = np.zeros((h, w), bool)
            mask[y0:y1, x0:x1] = sub
            box = (
                float(x0 + cols[0]),
                float(y0 + rows[0]),
                float(x0 + cols[-1] + 1),
                float(y0 + rows[-1] + 1),
            )
            visible.append(SceneObject(int(spec.class_index), mask, box))
    return Scene(image, class_map, visible, background)


def render_scene(rng: np.random.Generator, cfg: SceneConfig = SceneConfig()) -> Scene:
    """A random scene from `rng`: background, uniform(min_objects, max_objects) objects (the count before
    occlusion drops hidden ones), lighting and noise."""
    bg = _background_chw(rng, cfg)
    bg_view = np.moveaxis(bg, 0, 2)  # (H, W, 3) view, no copy
    specs: list[ObjectSpec] = []
    for _ in range(int(rng.integers(cfg.min_objects, cfg.max_objects + 1))):
        specs.append(random_object(rng, cfg, background=bg_view, others=specs))
    return _compose_chw(bg, specs, cfg, rng, None)


def scene_sample(seed: int, split: str, index: int, cfg: SceneConfig = SceneConfig()) -> Scene:
    """Sample `index` of a split, from its own random stream `sample_rng(seed, split, index)`."""
    return render_scene(sample_rng(seed, split, index), cfg)


def colorize(class_map: np.ndarray) -> np.ndarray:
    """uint8 (H, W, 3) visualisation of a class map with PALETTE."""
    return np.asarray(PALETTE, np.uint8)[class_map]
