"""FlyingChairs-style pairs with exact optical flow: textured layers, each with its own affine motion.

A pair is a background layer and `n` foreground layers (shapes and textures from the scene generator),
painted bottom to top. Layer k moves by an affine map A_k (frame-1 pixel -> frame-2 pixel): rotation,
scale and shear about its own centre plus a translation. Frame 1 paints every layer in place; frame 2
paints layer k at A_k^-1(q) for each frame-2 pixel q (inverse warping, bilinear). So for a frame-1 pixel p
whose top layer is k, the flow A_k(p) - p is exact, and p is occluded when A_k(p) leaves the frame or
lands where another layer is on top in frame 2.

Motion sizes are fractions of the image width: translations up to `max_motion` (a `large_motion` share of
the layers get up to twice that), the background moving less (a camera pan). Between the frames:
brightness and contrast change, optional blur, pixel noise. Thin bars are added as in real scenes
(poles, wires, branches), the structures flow methods lose first.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import cv2
import numpy as np

from cvnets.data.synthetic import sample_rng
from cvnets.data.synthetic.config import SceneConfig
from cvnets.data.synthetic.scenes import _noise_bank
from cvnets.data.synthetic.shapes import ObjectSpec, _signed_distance, random_object
from cvnets.data.synthetic.textures import _background_chw, _paint


@dataclass(frozen=True)
class FlowConfig:
    """Knobs of a pair; motions are fractions of the width, strengths in [0, 1]."""

    size: tuple[int, int] = (96, 128)  # (H, W)
    min_objects: int = 2
    max_objects: int = 6
    min_scale: float = 0.15  # object extent as a fraction of min(H, W)
    max_scale: float = 0.6
    max_motion: float = 0.15  # largest translation of a layer, fraction of the width
    large_motion: float = 0.1  # share of layers whose translation reaches up to 2 * max_motion
    background_motion: float = 0.5  # the background's translation range relative to the objects'
    max_rotation: float = 10.0  # degrees, objects (the background: a quarter of it)
    max_zoom: float = 0.1  # scale change 1 +- this, objects (the background: half of it)
    max_shear: float = 0.05
    thin: float = 0.3  # chance that one of the objects is a thin bar
    brightness: float = 0.08  # frame 2: added brightness up to +-this
    contrast: float = 0.1  # frame 2: contrast gain 1 +- this
    blur: float = 0.2  # chance of a slight blur of both frames
    noise: float = 0.01  # pixel noise std
    texture_strength: float = 1.0
    detail: float = 0.08  # fine texture (2-20 px features) on every layer: the std of its brightness

    def __post_init__(self) -> None:
        size = tuple(int(s) for s in self.size)
        if len(size) != 2 or not all(16 <= s <= 4096 for s in size):
            raise ValueError(f"size must be (H, W) with integers in [16, 4096], got {self.size!r}")
        object.__setattr__(self, "size", size)
        if not 0 <= self.min_objects <= self.max_objects <= 32:
            raise ValueError(
                f"need 0 <= min_objects <= max_objects <= 32, got {self.min_objects}, {self.max_objects}"
            )
        if not 0 < self.min_scale <= self.max_scale <= 1:
            raise ValueError(f"need 0 < min_scale <= max_scale <= 1, got {self.min_scale}, {self.max_scale}")
        if not 0 <= self.max_motion <= 0.5:
            raise ValueError(
                f"max_motion must be in [0, 0.5] (a fraction of the width), got {self.max_motion}"
            )
        for name in ("large_motion", "background_motion", "max_zoom", "max_shear", "thin", "brightness"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        for name in ("contrast", "blur", "noise", "texture_strength", "detail"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        if not 0 <= self.max_rotation <= 90:
            raise ValueError(f"max_rotation must be in [0, 90] degrees, got {self.max_rotation}")


@dataclass(frozen=True)
class FlowPair:
    """frame1, frame2: float32 (H, W, 3) in [0, 1]; flow: float32 (H, W, 2) (dx, dy) in pixels from frame 1
    to frame 2; occluded: bool (H, W), frame-1 pixels not visible in frame 2 (out of frame or covered)."""

    frame1: np.ndarray
    frame2: np.ndarray
    flow: np.ndarray
    occluded: np.ndarray


@dataclass(frozen=True)
class _Layer:
    colour: np.ndarray  # float32 (3, h, w) on its canvas
    alpha: np.ndarray  # float32 (h, w) in [0, 1]
    origin: tuple[float, float]  # frame coordinates (x, y) of canvas pixel (0, 0)
    motion: np.ndarray  # float64 (2, 3): frame-1 pixel (x, y, 1) -> frame-2 pixel


def _affine(
    rng: np.random.Generator, cfg: FlowConfig, centre: tuple[float, float], move: float, deform: float
) -> np.ndarray:
    """A random motion about `centre`: `move` scales the translation range, `deform` the rotation, zoom
    and shear ranges (1 for objects; the background moves and deforms less, like a camera)."""
    w = cfg.size[1]
    u = rng.random(6)
    reach = cfg.max_motion * (2.0 if u[0] < cfg.large_motion else 1.0)
    magnitude = w * reach * move * math.sqrt(u[1])  # sqrt: displacements spread over the disc
    angle = 2 * math.pi * u[2]
    rot = math.radians(cfg.max_rotation) * deform * (2 * u[3] - 1)
    zoom = 1.0 + cfg.max_zoom * deform * (2 * u[4] - 1)
    shear = cfg.max_shear * deform * (2 * u[5] - 1)
    c, s = math.cos(rot), math.sin(rot)
    m = zoom * np.array([[c, -s], [s, c]]) @ np.array([[1.0, shear], [0.0, 1.0]])
    centre = np.array(centre, np.float64)
    t = centre - m @ centre + magnitude * np.array([math.cos(angle), math.sin(angle)])
    return np.concatenate([m, t[:, None]], 1)


def _detail(rng: np.random.Generator, shape: tuple[int, int], strength: float) -> np.ndarray:
    """Fine colour texture (3, h, w) to add to a layer: 2-3 octaves of smooth noise with cells of 2 to
    ~20 px. The scene generator's textures vary over tens of pixels, too smooth to match patches on;
    real surfaces (and FlyingChairs' photos) have detail at every scale, which is what flow is read from.
    """
    h, w = shape
    out = np.zeros((h, w, 3), np.float32)
    for cell in rng.uniform(2.0, 4.0) * np.array([1.0, 2.5, 6.0])[: rng.integers(2, 4)]:
        gh, gw = max(2, int(h / cell) + 2), max(2, int(w / cell) + 2)
        lattice = rng.normal(0.0, 1.0, (gh, gw, 3)).astype(np.float32)
        lattice = lattice.mean(2, keepdims=True) * 0.7 + lattice * 0.3  # mostly brightness, some colour
        out += cv2.resize(lattice, (w, h), interpolation=cv2.INTER_CUBIC) * np.float32(
            strength * rng.uniform(0.3, 1)
        )
    return out.transpose(2, 0, 1)


def _object_layer(spec: ObjectSpec, motion: np.ndarray, rng: np.random.Generator, detail: float) -> _Layer:
    """An object painted on its bounding square, anti-aliased across the edge (alpha 0.5 - distance),
    with fine texture of strength `detail`."""
    r = spec.radius + 2.0
    cx, cy = spec.center
    x0, y0 = math.floor(cx - r), math.floor(cy - r)
    n = math.ceil(2 * r) + 2
    dx = np.arange(x0, x0 + n, dtype=np.float32) - np.float32(cx)
    dy = np.arange(y0, y0 + n, dtype=np.float32) - np.float32(cy)
    alpha = np.clip(0.5 - _signed_distance(spec, dx, dy), 0.0, 1.0).astype(np.float32)
    gx, gy = spec.shading
    shade = ((gx / spec.radius) * dx + 1.0)[None, :] + ((gy / spec.radius) * dy)[:, None]
    if spec.texture is None:
        colour = shade[None] * np.asarray(spec.color, np.float32)[:, None, None]
    else:
        colour = _paint(spec.texture, dx, dy) * shade
    if detail > 0:
        colour = colour + _detail(rng, alpha.shape, detail)
    return _Layer(colour.astype(np.float32), alpha, (float(x0), float(y0)), motion)


def _plan(cfg: FlowConfig, rng: np.random.Generator) -> list[_Layer]:
    """The background layer (on a canvas with a margin, so frame 2 never samples outside it) and objects."""
    h, w = cfg.size
    margin = math.ceil(2 * cfg.max_motion * cfg.background_motion * w + 0.15 * max(h, w)) + 2
    scene = SceneConfig(
        size=(h + 2 * margin, w + 2 * margin),
        min_scale=cfg.min_scale,
        max_scale=cfg.max_scale,
        texture_strength=cfg.texture_strength,
    )
    bg = _background_chw(rng, scene)
    if cfg.detail > 0:
        bg += _detail(rng, bg.shape[1:], cfg.detail * rng.uniform(0.3, 1.0))
    bg_motion = _affine(rng, cfg, ((w - 1) / 2, (h - 1) / 2), cfg.background_motion, 0.25)
    layers = [_Layer(bg, np.ones(bg.shape[1:], np.float32), (-margin, -margin), bg_motion)]
    frame_cfg = dataclasses.replace(scene, size=(h, w))
    under = np.moveaxis(bg[:, margin : margin + h, margin : margin + w], 0, 2)
    specs: list[ObjectSpec] = []
    n = int(rng.integers(cfg.min_objects, cfg.max_objects + 1))
    for i in range(n):
        spec = random_object(rng, frame_cfg, background=under, others=specs)
        if i == 0 and rng.random() < cfg.thin:  # a thin bar: a long, narrow rectangle
            spec = dataclasses.replace(spec, class_index=3, aspect=float(rng.uniform(0.04, 0.12)))
            spec = dataclasses.replace(spec, radius=spec.radius * 1.5)
        specs.append(spec)
        detail = cfg.detail * rng.uniform(0.0, 1.0)
        layers.append(_object_layer(spec, _affine(rng, cfg, spec.center, 1.0, 1.0), rng, detail))
    return layers


def _window(layer: _Layer, size: tuple[int, int], second: bool) -> tuple[int, int, int, int] | None:
    """The frame region (y0, y1, x0, x1) the layer's canvas can cover at frame 1 or 2; None if nothing."""
    h, w = size
    ch, cw = layer.alpha.shape
    ox, oy = layer.origin
    corners = np.array([[ox, oy], [ox + cw, oy], [ox, oy + ch], [ox + cw, oy + ch]], np.float64)
    if second:
        corners = corners @ layer.motion[:, :2].T + layer.motion[:, 2]
    x0, y0 = np.floor(corners.min(0)).astype(int) - 1
    x1, y1 = np.ceil(corners.max(0)).astype(int) + 2
    x0, y0, x1, y1 = max(0, x0), max(0, y0), min(w, x1), min(h, y1)
    return (y0, y1, x0, x1) if x0 < x1 and y0 < y1 else None


def _render(layers: list[_Layer], size: tuple[int, int], second: bool) -> tuple[np.ndarray, np.ndarray]:
    """One frame (3, H, W) and its top-layer map (H, W). Each layer is resampled (bilinear) on the frame
    window it can cover: in place at frame 1, pulled back by A^-1 at frame 2."""
    h, w = size
    img = np.empty((3, h, w), np.float32)
    top = np.zeros((h, w), np.int16)
    for k, layer in enumerate(layers):
        if k == 0 and not second:  # the background canvas is in place: a crop
            y0, x0 = round(-layer.origin[1]), round(-layer.origin[0])
            img[:] = layer.colour[:, y0 : y0 + h, x0 : x0 + w]
            continue
        window = (0, h, 0, w) if k == 0 else _window(layer, size, second)
        if window is None:
            continue
        y0, y1, x0, x1 = window
        ys, xs = np.mgrid[y0:y1, x0:x1].astype(np.float64)
        if second:
            m = np.linalg.inv(np.vstack([layer.motion, [0.0, 0.0, 1.0]]))[:2]
            xs, ys = m[0, 0] * xs + m[0, 1] * ys + m[0, 2], m[1, 0] * xs + m[1, 1] * ys + m[1, 2]
        mx = (xs - layer.origin[0]).astype(np.float32)
        my = (ys - layer.origin[1]).astype(np.float32)
        colour = cv2.remap(
            np.ascontiguousarray(layer.colour.transpose(1, 2, 0)),
            mx,
            my,
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REPLICATE,
        ).transpose(2, 0, 1)
        region = img[:, y0:y1, x0:x1]
        if k == 0:  # the background fills frame 2 (its canvas has a margin; edges replicate beyond)
            region[:] = colour
            continue
        alpha = cv2.remap(layer.alpha, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        region += alpha * (colour - region)
        top[y0:y1, x0:x1][alpha >= 0.5] = k
    return img, top


def render_pair(cfg: FlowConfig, rng: np.random.Generator) -> FlowPair:
    """One pair from `rng`: frames, exact flow and occlusion (see the module docstring)."""
    h, w = cfg.size
    layers = _plan(cfg, rng)
    img1, top1 = _render(layers, cfg.size, second=False)
    img2, top2 = _render(layers, cfg.size, second=True)
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    flow = np.zeros((h, w, 2), np.float32)
    occluded = np.zeros((h, w), bool)
    for k, layer in enumerate(layers):
        own = top1 == k
        if not own.any():
            continue
        m = layer.motion
        x2 = m[0, 0] * xs[own] + m[0, 1] * ys[own] + m[0, 2]
        y2 = m[1, 0] * xs[own] + m[1, 1] * ys[own] + m[1, 2]
        flow[own, 0] = x2 - xs[own]
        flow[own, 1] = y2 - ys[own]
        xi, yi = np.rint(x2).astype(np.intp), np.rint(y2).astype(np.intp)
        inside = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
        seen = np.zeros(len(xi), bool)
        seen[inside] = top2[yi[inside], xi[inside]] == k
        occluded[own] = ~seen
    img1, img2 = _photometric(cfg, rng, img1, img2)
    to_hwc = lambda a: np.ascontiguousarray(a.transpose(1, 2, 0))  # noqa: E731
    return FlowPair(to_hwc(img1), to_hwc(img2), flow, occluded)


def _photometric(cfg: FlowConfig, rng: np.random.Generator, img1: np.ndarray, img2: np.ndarray):
    """Lighting change on frame 2, optional blur of both, noise; clipped to [0, 1]."""
    u = rng.random(4)
    gain = 1.0 + cfg.contrast * (2 * u[0] - 1)
    offset = cfg.brightness * (2 * u[1] - 1)
    img2 = (img2 - 0.5) * np.float32(gain) + np.float32(0.5 + offset)
    if u[2] < cfg.blur:
        sigma = 0.5 + 0.7 * u[3]
        img1 = np.stack([cv2.GaussianBlur(c, (0, 0), sigma) for c in img1])
        img2 = np.stack([cv2.GaussianBlur(c, (0, 0), sigma) for c in img2])
    if cfg.noise > 0:
        img1 = img1 + _noise(rng, img1.shape) * np.float32(cfg.noise)
        img2 = img2 + _noise(rng, img2.shape) * np.float32(cfg.noise)
    return np.clip(img1, 0, 1, out=img1), np.clip(img2, 0, 1, out=img2)


def _noise(rng: np.random.Generator, shape: tuple[int, int, int]) -> np.ndarray:
    """Standard-normal pixel noise: a random crop of the scene generator's fixed bank (fast), fresh
    noise for images larger than it."""
    _, h, w = shape
    bank = _noise_bank()
    if h > bank.shape[1] or w > bank.shape[2]:
        return rng.standard_normal(shape, dtype=np.float32)
    oy, ox = rng.integers(0, bank.shape[1] - h + 1), rng.integers(0, bank.shape[2] - w + 1)
    return bank[:, oy : oy + h, ox : ox + w]


def flow_pair(seed: int, split: str, index: int, cfg: FlowConfig = FlowConfig()) -> FlowPair:
    """Pair `index` of a split: fixed by (seed, split, index), whatever the workers or batch size."""
    return render_pair(cfg, sample_rng(seed, split, index))
