"""Procedural fixed-camera videos with CDnet 2014 ground truth, one generator setting per challenge category.

A clip is a textured static scene (`textures`) in which objects of the scene generator (`shapes`) and
pedestrians (`walkers`: upright figures whose legs part as they walk) enter, move on smooth paths, stop,
start again and leave (`motion`), composed per frame with `scenes.compose`.
Ground truth uses CDnet 2014's values: 0 static, 50 hard shadow, 85 outside the region of interest,
170 unknown (a one-pixel band around every moving object's border), 255 motion.

Labelling rule for objects that stop (as CDnet labels intermittent object motion, e.g. its abandonedBox
and streetLight videos): an object that has moved since the clip began stays motion (255) while it stands
still, for as long as it is in view; an object standing still from the first frame (a parked car) is
background (0) until its first move, and the place it leaves is background.

The temporal ROI holds activity, as CDnet's are chosen to: the first object enters as the ROI begins and
is in full view by the middle of it (the others come and go at random), so no clip is scored on noise.

What every clip has, because real surveillance video has it: sensor noise, JPEG compression, a slow
drift of the light, objects from a few pixels to half the frame, some camouflaged against the background,
faint shadows (labelled 0: they are not motion), and optionally a region of interest with a flickering
overlay outside it. In a share of the day clips (`sun`) the sun goes in or out: the surfaces it lit
change by their own factor (blue the least: the skylight that stays is blue) within tens of frames,
faster than the empty background follows (outdoors, a facade darkens by 70 grey levels in 200 frames),
under a sharp facade edge or a drifting cloud's soft shadow; it is background (0). The categories
(CDnet's names) add their challenge on top:

| category | what the generator does |
| --- | --- |
| baseline | nothing more |
| dynamicBackground | rippling water, swaying foliage, thin-branched trees over the sky moving in gusts |
| cameraJitter | the whole frame shakes by a few pixels per frame |
| shadow | objects cast hard, soft-edged shadows, labelled 50 |
| intermittentObjectMotion | objects arrive and stop for long; a parked object drives away (a ghost) |
| badWeather | rain or snow streaks, haze (low contrast), slight blur |
| lowFramerate | motion several times faster per frame (large jumps) |
| nightVideos | low light, strong noise, headlights (motion) and their beams ahead (not), street lamps |
| thermal | one channel (replicated to RGB), low texture, warm (bright) objects with a halo |
| turbulence | heat-haze warping of the whole frame, small distant objects, haze and blur |

Each clip is a pure function of (seed, split, clip index); each frame's noise of (seed, split, clip,
frame), so any frame can be re-rendered alone.
"""

import dataclasses
import math
from dataclasses import dataclass

import cv2
import numpy as np

from cvnets.data.formats.cdnet import MOTION, OUTSIDE_ROI, SHADOW, UNKNOWN
from cvnets.data.synthetic import SPLITS
from cvnets.data.synthetic.fields import box_blur, remap, remap_nearest, smooth_field
from cvnets.data.synthetic.motion import Track, camera_shake, random_track
from cvnets.data.synthetic.scenes import (
    Lighting,
    ObjectSpec,
    SceneConfig,
    paint,
    random_background,
    random_object,
)
from cvnets.data.synthetic.shapes import mark
from cvnets.data.synthetic.trees import Tree, random_tree
from cvnets.data.synthetic.walkers import Walker, gait_phases, parts, random_walker

CATEGORIES: tuple[str, ...] = (
    "baseline",
    "dynamicBackground",
    "cameraJitter",
    "shadow",
    "intermittentObjectMotion",
    "badWeather",
    "lowFramerate",
    "nightVideos",
    "thermal",
    "turbulence",
)


@dataclass(frozen=True)
class VideoConfig:
    """Knobs of the procedural videos. Sizes are fractions of min(H, W)."""

    size: tuple[int, int] = (128, 128)  # (H, W)
    frames: int = 64
    warmup: int = 16  # frames before the temporal ROI (the background model's start-up)
    min_objects: int = 1
    max_objects: int = 4
    min_scale: float = 0.08  # object extent as a fraction of min(H, W)
    max_scale: float = 0.45
    min_speed: float = 0.004  # fraction of min(H, W) per frame
    max_speed: float = 0.03
    walkers: float = 0.4  # share of the moving objects that are pedestrians (`walkers`), not rigid shapes
    sun: float = 0.35  # share of the day clips where the sun goes in or out (lit surfaces change, locally)
    trees: float = 0.3  # share of dynamicBackground's moving regions that are trees (`trees`); 0: none
    categories: tuple[str, ...] = CATEGORIES

    def __post_init__(self) -> None:
        size = tuple(self.size)
        if len(size) != 2 or not all(isinstance(s, int) and 32 <= s <= 4096 for s in size):
            raise ValueError(f"size must be (H, W) with integers in [32, 4096], got {self.size!r}")
        object.__setattr__(self, "size", (int(size[0]), int(size[1])))
        if not (isinstance(self.frames, int) and self.frames >= 2):
            raise ValueError(f"frames must be an integer >= 2, got {self.frames!r}")
        if not (isinstance(self.warmup, int) and 0 <= self.warmup < self.frames):
            raise ValueError(f"warmup must be an integer in [0, frames), got {self.warmup!r}")
        if not 1 <= self.min_objects <= self.max_objects <= 16:
            raise ValueError(
                f"need 1 <= min_objects <= max_objects <= 16, got {self.min_objects}, {self.max_objects}"
            )
        if not 0 < self.min_scale <= self.max_scale <= 1:
            raise ValueError(f"need 0 < min_scale <= max_scale <= 1, got {self.min_scale}, {self.max_scale}")
        if not 0 < self.min_speed <= self.max_speed:
            raise ValueError(f"need 0 < min_speed <= max_speed, got {self.min_speed}, {self.max_speed}")
        for name in ("walkers", "sun", "trees"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"{name} is a share in [0, 1], got {getattr(self, name)!r}")
        cats = tuple(self.categories)
        unknown = [c for c in cats if c not in CATEGORIES]
        if not cats or unknown:
            raise ValueError(f"categories must be a non-empty list of {list(CATEGORIES)}, got {list(cats)}")
        object.__setattr__(self, "categories", cats)


@dataclass
class Clip:
    """One rendered clip: uint8 RGB frames, CDnet labels, its ROI and temporal ROI (1-based, inclusive)."""

    category: str
    frames: list[np.ndarray]  # uint8 (H, W, 3)
    groundtruth: list[np.ndarray]  # uint8 (H, W), CDnet labels
    roi: np.ndarray  # bool (H, W)
    temporal_roi: tuple[int, int]


def clip_rng(seed: int, split: str, clip: int, frame: int | None = None) -> np.random.Generator:
    """The random stream of a clip (frame None) or of one frame of it."""
    key = [seed, SPLITS[split], clip] + ([] if frame is None else [frame + 1])
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([0xB65, *key])))


def clip_category(cfg: VideoConfig, clip: int) -> str:
    """Categories take turns, so every category is in any run of len(categories) clips."""
    return cfg.categories[clip % len(cfg.categories)]


# ----------------------------------------------------------------------------------------- pixel helpers


_SQUARE = np.ones((3, 3), np.uint8)


def border_band(motion: np.ndarray, width: int) -> np.ndarray:
    """Pixels within `width` of the border of `motion` (inside or outside it): CDnet's unknown band."""
    m = motion.astype(np.uint8)
    grown = cv2.dilate(m, _SQUARE, iterations=width)
    shrunk = cv2.erode(m, _SQUARE, iterations=width)
    return grown.astype(bool) & ~shrunk.astype(bool)


def jpeg(frame: np.ndarray, quality: int) -> np.ndarray:
    """`frame` (uint8 RGB) after a JPEG round trip, as a camera or a CDnet folder delivers it."""
    bgr = cv2.cvtColor(frame, cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise RuntimeError("OpenCV could not JPEG-encode a frame")
    return cv2.cvtColor(cv2.imdecode(buf, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)


def _glow(size: tuple[int, int], cx: float, cy: float, sx: float, sy: float, angle: float) -> np.ndarray:
    """An anisotropic Gaussian (H, W) of peak 1 at (cx, cy), std sx along `angle`, sy across."""
    h, w = size
    c, s = math.cos(angle), math.sin(angle)
    dx = np.arange(w, dtype=np.float32)[None, :] - cx
    dy = np.arange(h, dtype=np.float32)[:, None] - cy
    u = (c * dx + s * dy) / sx
    v = (-s * dx + c * dy) / sy
    return np.exp(-0.5 * (u * u + v * v))


# ------------------------------------------------------------------------------------------------- clips


@dataclass
class _Plan:
    """Everything random about a clip, drawn once from its clip-level stream."""

    category: str
    canvas: tuple[int, int]
    jitter: int
    shake: np.ndarray
    scene: SceneConfig
    background: np.ndarray
    specs: list[ObjectSpec]
    tracks: list[Track]
    walkers: list[Walker | None]  # per object: how it walks, None for a rigid shape
    phases: list[np.ndarray | None]  # per object: gait phase per frame (walkers)
    shadow_offset: np.ndarray  # (dx, dy) per unit radius
    shadow_darkness: float  # 0: none
    shadow_labelled: bool
    light0: float
    light_drift: float
    sun: tuple[np.ndarray, np.ndarray, float, float, np.ndarray] | None  # (map, RGB change, start, frames, v)
    gain: tuple[float, float, float]
    noise: float
    quality: int
    roi: np.ndarray
    overlay_box: tuple[int, int, int, int] | None
    dynamic: list[tuple[np.ndarray, float, float, float, float]]  # (region alpha, amp, kx, ky, omega)
    trees: list[Tree]
    weather: dict | None
    haze: float
    blur: int
    night: bool
    lamps: list[tuple[float, float, float]]
    thermal: bool
    turbulence: float


def _plan(cfg: VideoConfig, rng: np.random.Generator, category: str) -> _Plan:
    h, w = cfg.size
    side = min(h, w)
    jitter = round(rng.uniform(0.01, 0.03) * side) if category == "cameraJitter" else 0
    canvas = (h + 2 * jitter, w + 2 * jitter)
    thermal = category == "thermal"
    scene = SceneConfig(
        size=canvas,
        texture_strength=float(rng.uniform(0.1, 0.25) if thermal else rng.uniform(0.5, 1.0)),
        clutter=float(rng.uniform(0.2, 0.8)),
        lighting=0.0,
        noise=0.0,
        min_scale=cfg.min_scale,
        max_scale=cfg.max_scale,
    )
    background = random_background(rng, scene)
    # Objects: sizes log-uniform (many small distant ones), speed per object, start times spread out.
    n = int(rng.integers(cfg.min_objects, cfg.max_objects + 1))
    lo, hi = cfg.min_scale, cfg.max_scale
    if category == "turbulence":
        lo, hi = lo, max(lo, min(hi, 0.18))
    frames = cfg.frames
    time_scale = float(rng.uniform(3.0, 6.0)) if category == "lowFramerate" else 1.0
    specs, tracks, walkers = [], [], []
    n_parked = int(category == "intermittentObjectMotion" and rng.random() < 0.7)
    for k in range(n + n_parked):
        scale = math.exp(rng.uniform(math.log(lo), math.log(hi)))
        obj_cfg = dataclasses.replace(scene, min_scale=scale, max_scale=scale)
        spec = random_object(rng, obj_cfg, background=background)
        if thermal:  # warm bodies: brighter than what is around them
            spec = dataclasses.replace(spec, color=np.full(3, rng.uniform(0.7, 1.0), np.float32))
        elif category == "nightVideos":  # lit bodies stand out a little from the dark street
            spec = dataclasses.replace(spec, color=np.clip(spec.color * 1.3 + 0.15, 0, 1).astype(np.float32))
        elif rng.random() < 0.2:  # camouflage: close to the background's colour where it starts
            cx, cy = (int(np.clip(c, 0, s - 1)) for c, s in zip(spec.center, canvas[::-1], strict=True))
            near = background[cy, cx] + rng.uniform(-0.12, 0.12, 3).astype(np.float32)
            spec = dataclasses.replace(spec, color=np.clip(near, 0, 1).astype(np.float32), texture=None)
        speed = side * math.exp(rng.uniform(math.log(cfg.min_speed), math.log(cfg.max_speed))) * time_scale
        parked = k >= n  # parked objects are vehicles: rigid shapes
        walkers.append(
            random_walker(rng, spec, thermal) if not parked and rng.random() < cfg.walkers else None
        )
        stop = 0
        if category == "intermittentObjectMotion" and not parked:
            stop = int(rng.integers(frames // 3, frames))
        elif rng.random() < 0.4:
            stop = int(rng.integers(2, max(3, frames // 5)))
        # Objects enter after the first half of the warm-up, so the empty background (the median of the
        # warm-up frames) can see the scene without them; only parked objects are there from the start.
        start = int(rng.integers(cfg.warmup // 2, max(cfg.warmup // 2 + 1, frames - 8)))
        if k == 0:  # CDnet's temporal ROIs hold activity: the first object enters as the ROI begins,
            # fast enough to be in full view (2 radii + margin) within the first half of the ROI
            start = int(rng.integers(cfg.warmup // 2, cfg.warmup + 1))
            speed = max(speed, (2 * spec.radius + 2) / max(1.0, (frames - cfg.warmup) / 2))
        if category == "intermittentObjectMotion" and not parked:  # arrives once the empty bg is learnt
            start = int(rng.integers(cfg.warmup // 2 + 1, cfg.warmup + 9))
        parked_until = int(rng.integers(cfg.warmup, frames)) if parked else None
        tracks.append(
            random_track(rng, canvas, frames, spec.radius, speed, start, stop, parked_until=parked_until)
        )
        specs.append(spec)
    # Shadows: faint everywhere sometimes (background-like), hard and labelled in `shadow`.
    angle = rng.uniform(0, 2 * math.pi)
    shadow_offset = np.array([math.cos(angle), math.sin(angle)]) * rng.uniform(0.3, 0.9)
    if category == "shadow":
        darkness, labelled = float(rng.uniform(0.35, 0.65)), True
    elif rng.random() < 0.6 and not thermal:  # soft, faint shadows: CDnet labels only hard ones
        darkness, labelled = float(rng.uniform(0.1, 0.5)), False
    else:
        darkness, labelled = 0.0, False
    night = category == "nightVideos"
    light0 = float(rng.uniform(-0.1, 0.1))
    sun = None
    if not night and not thermal and rng.random() < cfg.sun:
        # The sun goes behind a cloud (or comes out): the surfaces it lit darken (brighten) by their own
        # factor within tens of frames, faster than the empty background follows, sharp-edged at a facade,
        # soft under a drifting cloud's shadow. Background (0) in the ground truth, as CDnet labels it.
        field = smooth_field(rng, canvas, int(rng.integers(2, 6)))
        edge = float(math.exp(rng.uniform(math.log(4.0), math.log(40.0))))
        lit = np.clip((field - rng.uniform(-0.3, 0.3)) * edge + 0.5, 0.0, 1.0).astype(np.float32)
        # what the sun adds is warm, the skylight that stays is blue: blue changes least (a sunlit facade
        # going into shade on a real video lost 48%, 45% and 39% of its red, green and blue)
        change = float(rng.uniform(-0.55, -0.15) if rng.random() < 0.7 else rng.uniform(0.1, 0.3))
        tint = float(rng.uniform(0.0, 0.25))
        change_rgb = (change * np.array([1.0, 1.0 - 0.5 * tint, 1.0 - tint])).astype(np.float32)
        start = float(rng.uniform(cfg.warmup // 2, max(cfg.warmup // 2, cfg.frames - 8)))  # short clips too
        velocity = rng.uniform(-0.8, 0.8, 2).astype(np.float32) * float(rng.random() < 0.5)
        sun = (lit, change_rgb, start, float(rng.uniform(8, 40)), velocity)
    gain = tuple(float(g) for g in rng.uniform(0.9, 1.1, 3))
    if night:
        gain = tuple(float(g) * float(rng.uniform(0.35, 0.6)) for g in gain)
    # Region of interest: sometimes a half-plane is left out, with a flickering overlay in it.
    roi = np.ones((h, w), bool)
    overlay_box = None
    if rng.random() < 0.3:
        a = rng.uniform(0, 2 * math.pi)
        yy, xx = np.mgrid[0:h, 0:w]
        proj = (xx - w / 2) * math.cos(a) + (yy - h / 2) * math.sin(a)
        roi = proj < np.quantile(proj, rng.uniform(0.75, 0.92))
        out = np.argwhere(~roi)
        if len(out):
            y0, x0 = out[len(out) // 2]
            overlay_box = (int(y0), int(x0), int(max(3, side * 0.05)), int(max(6, side * 0.2)))
            roi[y0 : y0 + overlay_box[2], x0 : x0 + overlay_box[3]] = False  # the overlay is never scored
    dynamic, trees = [], []
    if category == "dynamicBackground":
        for _ in range(int(rng.integers(1, 3))):
            kind = rng.random()  # trees=0 draws what the generator drew before trees existed
            if kind >= 1.0 - cfg.trees:  # a tree: thin branches over the sky, each part swaying in gusts
                background, tree = random_tree(rng, background, side)
                trees.append(tree)
            elif kind < (1.0 - cfg.trees) / 2:  # water: a band with ripples
                y = np.arange(canvas[0], dtype=np.float32)[:, None]
                c0, c1 = sorted(rng.uniform(0.3, 1.0, 2) * canvas[0])
                region = ((y > c0) & (y < c1 + 4)).astype(np.float32) * np.ones((1, canvas[1]), np.float32)
                region = box_blur(region, 2)
                dynamic.append(
                    (region, float(rng.uniform(1.0, 3.0)), 0.35, 0.9, float(rng.uniform(0.5, 1.2)))
                )
            else:  # foliage: a blob that sways
                f = smooth_field(rng, canvas, 3)
                region = np.clip((f - rng.uniform(0.2, 0.5)) * 4, 0, 1)
                dynamic.append(
                    (region, float(rng.uniform(1.5, 4.0)), 0.08, 0.05, float(rng.uniform(0.2, 0.6)))
                )
    weather = None
    haze, blur = 0.0, 0
    if category == "badWeather":
        snow = rng.random() < 0.5
        count = int(rng.uniform(0.003, 0.012) * h * w)
        weather = {
            "snow": snow,
            "xy": rng.uniform(0, 1, (count, 2)) * (w, h),
            "v": np.array([rng.uniform(-1.5, 1.5), rng.uniform(1.5, 3.0) if snow else rng.uniform(5, 10)]),
            "alpha": float(rng.uniform(0.35, 0.8)),
        }
        haze, blur = float(rng.uniform(0.2, 0.45)), int(rng.integers(0, 2))
    if category == "turbulence":
        haze, blur = float(rng.uniform(0.1, 0.3)), 1
    lamps = []
    if night:
        lamps = [
            (rng.uniform(0, w), rng.uniform(0, h * 0.6), rng.uniform(0.05, 0.15) * side) for _ in range(2)
        ]
    noise = float(rng.uniform(0.03, 0.06) if night else rng.uniform(0.004, 0.025))
    return _Plan(
        category=category,
        canvas=canvas,
        jitter=jitter,
        shake=camera_shake(rng, frames, jitter) if jitter else np.zeros((frames, 2), np.int64),
        scene=dataclasses.replace(scene, noise=noise),
        background=background,
        specs=specs,
        tracks=tracks,
        walkers=walkers,
        phases=[
            None if wk is None else gait_phases(wk, tr.centers)
            for wk, tr in zip(walkers, tracks, strict=True)
        ],
        shadow_offset=shadow_offset,
        shadow_darkness=darkness,
        shadow_labelled=labelled,
        light0=light0,
        sun=sun,
        light_drift=float(rng.uniform(-0.12, 0.12)),
        gain=gain,
        noise=noise,
        quality=int(rng.integers(45, 96)),
        roi=roi,
        overlay_box=overlay_box,
        dynamic=dynamic,
        trees=trees,
        weather=weather,
        haze=haze,
        blur=blur,
        night=night,
        lamps=lamps,
        thermal=thermal,
        turbulence=float(rng.uniform(0.3, 1.0)) if category == "turbulence" else 0.0,
    )


def _shapes_at(plan: _Plan, k: int, t: int, shift: np.ndarray | None = None) -> list[ObjectSpec]:
    """What object k draws in frame t (a shape, or a walker's parts), its centre moved by `shift`."""
    track = plan.tracks[k]
    c = track.centers[t] if shift is None else track.centers[t] + shift
    center = (float(c[0]), float(c[1]))
    walker = plan.walkers[k]
    if walker is None:
        return [dataclasses.replace(plan.specs[k], center=center)]
    return parts(walker, center, tuple(track.heading[t].tolist()), float(plan.phases[k][t]))


def _background_at(plan: _Plan, t: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """The frame-t background (before objects) and its hard-shadow mask of moving objects."""
    bg = plan.background
    for region, amp, kx, ky, omega in plan.dynamic:
        h, w = plan.canvas
        x = np.arange(w, dtype=np.float32)[None, :]
        y = np.arange(h, dtype=np.float32)[:, None]
        dx = amp * region * np.sin(kx * y + omega * t + 0.7 * np.sin(ky * x))
        dy = 0.5 * amp * region * np.cos(ky * x + 1.3 * omega * t)
        moved = remap(bg, dx, dy)
        sparkle = np.clip(smooth_field(rng, plan.canvas, 16) - 0.6, 0, 1) * region * 0.4  # glints
        bg = moved + sparkle[..., None]
    for tree in plan.trees:
        bg = tree.over(bg, t)
    shadow_mask = np.zeros(plan.canvas, bool)
    if plan.shadow_darkness > 0:
        shade = np.zeros(plan.canvas, bool)  # where any object's shadow falls; hard: a moving one's
        hard = np.zeros(plan.canvas, bool)
        for k, (spec, track) in enumerate(zip(plan.specs, plan.tracks, strict=True)):
            casters = _shapes_at(plan, k, t, plan.shadow_offset * spec.radius)
            if plan.walkers[k] is None:  # a shape's shadow is squashed; a walker's falls as its parts
                casters = [dataclasses.replace(c, aspect=c.aspect * 0.8) for c in casters]
            for caster in casters:
                mark(caster, hard if track.moving[t] else shade)
        shade |= hard
        soft = box_blur(shade, max(1, round(min(plan.canvas) * 0.008)))
        bg = bg * (1.0 - plan.shadow_darkness * soft)[..., None]
        if plan.shadow_labelled:
            shadow_mask = box_blur(hard, 1) > 0.5
    return bg.astype(np.float32), shadow_mask


def render_frame(plan: _Plan, t: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Frame t of a planned clip: uint8 (H, W, 3) and its CDnet labels uint8 (H, W)."""
    bg, shadow = _background_at(plan, t, rng)
    placed = [(s, bool(tr.moving[t])) for k, tr in enumerate(plan.tracks) for s in _shapes_at(plan, k, t)]
    still = [s for s, m in placed if not m]
    if still:  # parked objects are part of the background until they move: painted first, unlit
        bg = paint(bg, still, dataclasses.replace(plan.scene, noise=0.0), rng, Lighting())[0]
    moving = [s for s, m in placed if m]
    drift = plan.light0 + plan.light_drift * t / max(1, len(plan.shake) - 1)
    light = Lighting(brightness=drift, gain=plan.gain)
    img, class_map = paint(bg, moving, plan.scene, rng, light)
    motion = class_map > 0
    if plan.sun is not None:
        lit, change, start, frames, velocity = plan.sun
        ramp = min(1.0, max(0.0, (t - start) / frames))
        if ramp > 0:
            ramp = ramp * ramp * (3 - 2 * ramp)  # smoothstep
            if velocity.any():  # a cloud's shadow drifts
                lit = remap(
                    lit,
                    np.full(lit.shape, -velocity[0] * t, np.float32),
                    np.full(lit.shape, -velocity[1] * t, np.float32),
                )
            img = img * (1.0 + lit[..., None] * (change * np.float32(ramp)))
    h, w = plan.canvas
    if plan.night:
        add = np.zeros((h, w), np.float32)
        for lx, ly, r in plan.lamps:
            add += 0.5 * _glow(plan.canvas, lx, ly, r, r, 0.0)
        for spec, track, walker in zip(plan.specs, plan.tracks, plan.walkers, strict=True):
            if not track.moving[t] or walker is not None:  # vehicles carry lights, pedestrians do not
                continue
            (cx, cy), (hx, hy) = track.centers[t], track.heading[t]
            a = math.atan2(hy, hx)
            r = spec.radius
            beam = _glow(plan.canvas, cx + hx * r * 1.8, cy + hy * r * 1.8, r * 1.2, r * 0.5, a)
            add += 0.15 * beam
            for side in (-1, 1):
                px, py = cx + hx * r * 0.8 - hy * r * 0.45 * side, cy + hy * r * 0.8 + hx * r * 0.45 * side
                lamp = _glow(plan.canvas, px, py, r * 0.18 + 0.6, r * 0.18 + 0.6, 0.0)
                add += 1.5 * lamp
                motion |= lamp > 0.5  # the lamp is part of the vehicle (its glow on the road is not)
        img = img + add[..., None] * np.array([1.0, 0.95, 0.8], np.float32)
    if plan.weather is not None:
        wx = plan.weather
        xy = (wx["xy"] + wx["v"] * t) % (w, h)
        length = 2 if wx["snow"] else 6
        layer = np.zeros((h, w), np.float32)
        for k in range(length):
            p = xy + wx["v"] * (k / max(1, length - 1)) * (0.3 if wx["snow"] else 1.0)
            xi, yi = p[:, 0].astype(np.intp) % w, p[:, 1].astype(np.intp) % h
            layer[yi, xi] = 1.0
        if wx["snow"]:
            layer = np.maximum(layer, box_blur(layer, 1) * 2.5)
        img = img + (np.clip(layer, 0, 1) * wx["alpha"])[..., None] * (1.0 - img)
    if plan.haze > 0:
        img = img * (1.0 - plan.haze) + plan.haze * np.float32(0.6)
    if plan.thermal:
        gray = img @ np.array([0.299, 0.587, 0.114], np.float32)
        halo = box_blur(motion.astype(np.float32), max(1, int(min(h, w) * 0.02))) * 0.12
        img = np.repeat((gray + halo)[..., None], 3, axis=2)
    if plan.turbulence > 0:
        amp = plan.turbulence
        dx = amp * smooth_field(rng, plan.canvas, 10)
        dy = amp * smooth_field(rng, plan.canvas, 10)
        img = remap(img, dx, dy)
        motion = remap_nearest(motion, dx, dy)
    if plan.blur:
        img = box_blur(img, plan.blur)
    j = plan.jitter
    if j:
        ox, oy = plan.shake[t]
        y0, x0 = j + int(oy), j + int(ox)
        hh, ww = h - 2 * j, w - 2 * j
        img, motion = img[y0 : y0 + hh, x0 : x0 + ww], motion[y0 : y0 + hh, x0 : x0 + ww]
        shadow = shadow[y0 : y0 + hh, x0 : x0 + ww]
    frame = (np.clip(img, 0, 1) * 255 + 0.5).astype(np.uint8)
    if plan.overlay_box is not None:  # a flickering timestamp-like overlay, outside the ROI
        y0, x0, bh, bw = plan.overlay_box
        patch = frame[y0 : y0 + bh, x0 : x0 + bw]
        patch[...] = np.where(rng.random(patch.shape[:2]) < 0.5, 235, 20)[..., None]
    frame = jpeg(frame, plan.quality)
    side = min(frame.shape[:2])
    gt = np.zeros(frame.shape[:2], np.uint8)
    gt[shadow & ~motion] = SHADOW
    gt[border_band(motion, max(1, round(side / 160)))] = UNKNOWN
    gt[motion & (gt != UNKNOWN)] = MOTION
    gt[~plan.roi] = OUTSIDE_ROI
    return frame, gt


def render_clip(cfg: VideoConfig, seed: int, split: str, index: int, frames: int | None = None) -> Clip:
    """Clip `index` of a split, every frame rendered, or only its first `frames` (each frame is the same
    either way: a training sample needs none after the last it is judged on, the background model only
    looks back)."""
    category = clip_category(cfg, index)
    plan = _plan(cfg, clip_rng(seed, split, index), category)
    n = cfg.frames if frames is None else frames
    if not 1 <= n <= cfg.frames:
        raise ValueError(f"frames must be in 1..{cfg.frames}, got {frames}")
    rendered = (render_frame(plan, t, clip_rng(seed, split, index, t)) for t in range(n))
    images, gts = zip(*rendered, strict=True)
    return Clip(category, list(images), list(gts), plan.roi, (cfg.warmup + 1, cfg.frames))
