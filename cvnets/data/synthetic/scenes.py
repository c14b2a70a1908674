"""Procedural RGB shape scenes: textured backgrounds, five classes of occluding shapes, lighting and noise.

Shared by segmentation (class map), detection (boxes from the visible masks) and background subtraction
(objects moving over one static background). The pieces compose:

    bg = random_background(rng, cfg)                      # float32 (H, W, 3), lighting-free
    specs = []
    for _ in range(n):                                    # ObjectSpec: class, geometry, appearance
        specs.append(random_object(rng, cfg, background=bg, others=specs))
    scene = compose(bg, specs, cfg, rng)                  # paint in list order, light, add noise

which is `render_scene`; a video is `paint` (compose's image and class map alone) per frame with specs
moved by `dataclasses.replace(spec, center=(x, y))` and one fixed `Lighting` (see `random_lighting`).

This module composes; the parts live in `config` (classes, SceneConfig), `textures` (colour fields,
backgrounds) and `shapes` (objects, signed distances, drawing), and are re-exported here. Objects are
painted bottom to top; the instance map keeps the top-most mask per pixel, and masks, boxes and the class
map all come from it, so occluded parts are never labelled and a fully occluded object is dropped.

Speed: ~1.4 ms per default 128x128 scene on one core. Only pure numpy, and few calls: pixel noise is a
random crop of a fixed Gaussian bank, images are channel-first inside.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cvnets.data.synthetic import sample_rng
from cvnets.data.synthetic.config import CLASS_NAMES, NUM_CLASSES, PALETTE, SceneConfig
from cvnets.data.synthetic.shapes import STAR_INNER_RATIO, ObjectSpec, _draw, object_mask, random_object
from cvnets.data.synthetic.textures import Texture, _background_chw, random_background, random_texture

__all__ = [
    "CLASS_NAMES",
    "NUM_CLASSES",
    "PALETTE",
    "STAR_INNER_RATIO",
    "Lighting",
    "ObjectSpec",
    "Scene",
    "SceneConfig",
    "SceneObject",
    "Texture",
    "apply_lighting",
    "colorize",
    "compose",
    "object_mask",
    "paint",
    "random_background",
    "random_lighting",
    "random_object",
    "random_texture",
    "render_scene",
    "scene_sample",
]

_BANK_SIZE = 512  # side of the fixed pixel-noise bank; larger images draw fresh noise (slower)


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


_NO_LIGHTING = Lighting()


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
    if light == _NO_LIGHTING:  # exact either way: x * 1 + 0 is x
        if out is None:
            return img
        np.copyto(out, img)
        return out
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
    return _compose_chw(_channel_first(background, cfg), objects, cfg, rng, lighting)


def paint(
    background: np.ndarray,
    objects: Sequence[ObjectSpec],
    cfg: SceneConfig,
    rng: np.random.Generator,
    lighting: Lighting | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """`compose` without what only a still scene needs (the lit background, each object's visible mask and
    box): the image and the class map, the same to the bit and drawing the same random numbers. For
    callers that render many frames of one scene (videos)."""
    image, class_map, *_ = _paint(_channel_first(background, cfg), objects, cfg, rng, lighting)
    return image, class_map


def _channel_first(background: np.ndarray, cfg: SceneConfig) -> np.ndarray:
    """A float32 (3, H, W) copy of a (H, W, 3) background of the configured size (painted in place)."""
    h, w = cfg.size
    if background.shape != (h, w, 3):
        raise ValueError(f"background must have shape {(h, w, 3)} (cfg.size + RGB), got {background.shape}")
    return np.array(np.moveaxis(background, 2, 0), np.float32, order="C")


def _paint(img, objects, cfg, rng, lighting):
    """Paint `objects` into the channel-first `img` (overwritten), light it, add noise: the image (H, W, 3)
    in [0, 1], the class map, the instance map and each object's region (`_draw`)."""
    h, w = cfg.size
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
    return image, class_map, ids, regions, light


def _compose_chw(bg, objects, cfg, rng, lighting) -> Scene:
    """compose() on a channel-first background that it may overwrite; outputs are written channel-last
    through transposed views (a transpose for free)."""
    h, w = cfg.size
    image, class_map, ids, regions, light = _paint(bg.copy(), objects, cfg, rng, lighting)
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
