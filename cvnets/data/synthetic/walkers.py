"""Pedestrians for the procedural videos: upright articulated figures whose legs and arms swing as they walk.

Most of what moves in front of a fixed surveillance camera is people: tall, thin, upright, with legs that
part and close every step and gaps of background between them and between the people of a group. The
scene generator's shapes are compact and rigid, so a network that sees only them learns to fill the
concavities of a moving region; walkers teach it not to. A walker is a few parts of the scene generator
(an ellipse head and torso, rectangle limbs), posed per frame from the distance it has travelled, and drawn
and labelled like any other object (every part is motion).

Geometry, in units of the figure's height H (= 2 x its spec's radius): head centre 0.08 below the top,
torso from 0.16 to 0.54, hips at 0.5, legs 0.46 long to the feet, shoulders at 0.2, arms 0.34 long. One
gait cycle (two steps) per `stride` x H travelled; legs swing by up to `swing` radians each way, the arms
against them by half that. Seen from the side (moving across the image) the legs part fully; walking
towards or away from the camera, by the horizontal share of the heading only.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from cvnets.data.synthetic.shapes import ObjectSpec

ELLIPSE, RECTANGLE = 1, 3  # the scene generator's class indices used for the parts
MIN_HALF_WIDTH = 0.6  # px: thinner limbs would cover no pixel centre


@dataclass(frozen=True, eq=False)
class Walker:
    """How one pedestrian looks and walks; `parts` poses it at a point of its track."""

    body: ObjectSpec  # its colour dresses the torso and arms, its texture the torso; radius = half the height
    legs: np.ndarray  # float32 (3,): trouser colour
    head: np.ndarray  # float32 (3,): head colour
    width: float  # torso half-width in units of H (0.09-0.13)
    stride: float  # H travelled per gait cycle
    swing: float  # leg swing amplitude, radians
    phase: float  # gait phase at the start of the clip


def random_walker(rng: np.random.Generator, body: ObjectSpec, thermal: bool = False) -> Walker:
    """A walker dressed from `body` (its colour, texture and size): trousers darker or of another colour."""
    u = rng.random(8).tolist()
    if thermal:  # a warm body is warm all over
        legs = head = np.asarray(body.color, np.float32)
    else:
        legs = (np.array(u[:3]) * (0.25 + 0.6 * u[3])).astype(np.float32)
        head = np.asarray(body.color, np.float32) * np.float32(0.5 + 0.5 * u[4]) + np.float32(0.1)
    return Walker(
        body=body,
        legs=np.clip(legs, 0, 1).astype(np.float32),
        head=np.clip(head, 0, 1).astype(np.float32),
        width=0.09 + 0.04 * u[5],
        stride=0.7 + 0.4 * u[6],
        swing=0.3 + 0.25 * u[7],
        phase=2 * math.pi * float(rng.random()),
    )


def gait_phases(walker: Walker, centers: np.ndarray) -> np.ndarray:
    """The gait phase per frame of a track's `centers` (T, 2): it advances with the distance travelled."""
    steps = np.linalg.norm(np.diff(centers, axis=0), axis=1)
    travelled = np.concatenate([[0.0], np.cumsum(steps)])
    height = 2.0 * walker.body.radius
    return walker.phase + 2 * math.pi * travelled / (walker.stride * height)


def _limb(hinge: tuple[float, float], length: float, half_width: float, angle: float, color) -> ObjectSpec:
    """A rectangle hanging from `hinge` (x, y), `angle` radians from straight down (positive: to +x)."""
    d = (math.sin(angle), math.cos(angle))
    half = 0.5 * length
    hw = max(half_width, MIN_HALF_WIDTH)
    centre = (hinge[0] + half * d[0], hinge[1] + half * d[1])
    return ObjectSpec(RECTANGLE, centre, math.hypot(half, hw), hw / half, math.atan2(d[1], d[0]), color=color)


def parts(
    walker: Walker, center: tuple[float, float], heading: tuple[float, float], phase: float
) -> list[ObjectSpec]:
    """The walker's parts (ObjectSpecs, back to front) standing at `center` with the gait at `phase`."""
    b = walker.body
    h = 2.0 * b.radius
    cx, top = center[0], center[1] - 0.5 * h
    side = abs(heading[0])  # the legs part as much as the walk runs across the image
    swing = walker.swing * side * math.sin(phase)
    hip = 0.045 * h
    leg_hw, arm_hw = 0.045 * h, 0.035 * h
    out = []
    for s in (-1, 1):  # legs, then arms behind the torso, swinging against them
        out.append(_limb((cx + s * hip, top + 0.5 * h), 0.46 * h, leg_hw, s * swing, walker.legs))
    for s in (-1, 1):
        shoulder = (cx + s * (walker.width + 0.02) * h, top + 0.2 * h)
        out.append(_limb(shoulder, 0.34 * h, arm_hw, -0.5 * s * swing, b.color))
    torso_half = 0.19 * h
    out.append(
        dataclasses.replace(
            b,
            class_index=ELLIPSE,
            center=(cx, top + 0.35 * h),
            radius=torso_half,
            aspect=min(1.0, walker.width * h / torso_half),
            angle=0.5 * math.pi,
            shading=(0.0, 0.0),
        )
    )
    out.append(
        ObjectSpec(ELLIPSE, (cx, top + 0.08 * h), max(0.08 * h, 0.8), 0.85, 0.5 * math.pi, color=walker.head)
    )
    return out
