"""The streaming background model of background subtraction: one rule for training, evaluation and runtime.

The network sees each frame beside two background estimates, in the spirit of BSUV-Net (Tezcan et al.,
WACV 2020): an *empty* background, the scene without the objects that move in it, and a *recent* one,
what the scene has looked like lately (light drift, objects that stopped). The rule, per pixel and channel:

- empty: the median of the first `EMPTY_FRAMES` (16) frames (of the frames so far, before that); after
  them it follows slow light changes only, by the sign-step rule below with `EMPTY_STEP` = 0.25 grey
  levels per frame, so an object that stops is absorbed only after hundreds of frames;
- recent: a running median by the sign-step rule (McFarlane & Schofield, 1995) with `RECENT_STEP` = 2:
  an object that stops with a contrast of 60 is absorbed in about 30 frames, and a pedestrian crossing a
  pixel in 10 frames pulls it by at most 20 levels.

    B <- B + clip(frame - B, -step, step)        (grey levels, float32)

A shaking camera (CDnet's cameraJitter) is registered before the rule runs: the estimates live on a
canvas `MAX_SHAKE` (5%) of the frame's shorter side larger on every side than frame 0, and a frame is
placed at the whole-pixel offset that fits it to the empty background best. The fit is the mean clipped
colour difference over the frame's inner part, each channel's mean difference removed (a change of light
is not a shift; colour, since a green and a grey of equal brightness tell a shift that grey levels
cannot); every offset is tried on every s-th pixel, then steps of one pixel descend the fit at full
resolution, and the result competes with the previous offset and none: an offset must fit `SHIFT_GAIN`
(10%) better than none. Per frame that test alone moved a few fixed-camera videos (rain streaks, heat
haze, a light change over a smooth scene, each frame's error carried into the next), so it is decided
per video: during the first `EMPTY_FRAMES` frames each is tried against the unregistered background, and
only once `SHAKEN_CLAIMS` (3) of them, and `SHAKEN_SHARE` (30%) of the frames so far, fit an offset
is the video taken as shaken and every later frame registered. A fixed camera is never moved and, after
its first 16 frames, costs nothing more. The canvas keeps what the camera has seen at any offset (while
the median is taken, each frame is edge-extended to it), so a frame judged at an offset has backgrounds
up to its borders.

Frame t is judged against the estimates *before* it updates them (frame 0 against itself). numpy (and
OpenCV for the registration's arithmetic), deterministic; `cvnets.data.bgs` (training data, evaluation)
and `cvnets.runtime.bgs` (deployment) both call `BackgroundModel.step`, so all three see the same inputs
for the same frames.
"""

import cv2
import numpy as np

EMPTY_FRAMES = 16
EMPTY_STEP = 0.25
RECENT_STEP = 2.0
MAX_SHAKE = 0.05  # largest camera shake followed, a fraction of min(H, W) (0: a camera that never moves)
SHIFT_GAIN = 0.1  # an offset must lower the registration cost by this share against no offset
SHAKEN_CLAIMS = 3  # a video counts as shaken once this many of its first frames fit an offset,
SHAKEN_SHARE = 0.3  # and this share of the frames so far
_CLIP = 24.0  # grey levels: a colour difference counts at most this much in the registration cost


class BackgroundModel:
    """The empty and recent background of one video, updated one uint8 RGB frame at a time."""

    def __init__(self) -> None:
        self.frames_seen = 0
        self.margin = 0  # canvas border (px) around frame 0: how far the camera may shake
        self.offset = (0, 0)  # (dy, dx) of the last frame against frame 0
        self.shaken = False  # registration is on (the video's first frames showed a shaking camera)
        self.claims = 0  # frames so far that fitted an offset better than none
        self.sorted: np.ndarray | None = None  # uint8 (EMPTY_FRAMES, H', W', 3): the first frames, sorted
        self.empty: np.ndarray | None = None  # float32 (H', W', 3) canvas, grey levels [0, 255]
        self.recent: np.ndarray | None = None

    def reset(self) -> None:
        self.__init__()

    def copy(self) -> "BackgroundModel":
        """An independent copy (to resume a stream from a snapshot)."""
        other = BackgroundModel()
        other.frames_seen, other.margin, other.offset = self.frames_seen, self.margin, self.offset
        other.shaken, other.claims = self.shaken, self.claims
        for name in ("sorted", "empty", "recent"):
            value = getattr(self, name)
            setattr(other, name, None if value is None else value.copy())
        return other

    def step(self, frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The (empty, recent) backgrounds to judge `frame` by, as float32 (H, W, 3) in [0, 1]; then update.

        `frame`: uint8 (H, W, 3). Returned arrays are new (the caller may keep them).
        """
        if frame.dtype != np.uint8 or frame.ndim != 3 or frame.shape[2] != 3:
            raise ValueError(f"frames must be uint8 (H, W, 3), got {frame.dtype} {frame.shape}")
        h, w = frame.shape[:2]
        f = frame.astype(np.float32)
        if self.recent is None:
            m = self.margin = round(MAX_SHAKE * min(h, w)) if min(h, w) >= 32 else 0
            self.sorted = np.empty((EMPTY_FRAMES, h + 2 * m, w + 2 * m, 3), np.uint8)
            self.empty = _extend(f, m, m, m)
            self.recent = self.empty.copy()
        elif self.recent.shape != (h + 2 * self.margin, w + 2 * self.margin, 3):
            size = (self.recent.shape[0] - 2 * self.margin, self.recent.shape[1] - 2 * self.margin)
            raise ValueError(f"frame size changed from {size} to {frame.shape[:2]}")
        elif self.margin and (self.shaken or self._may_shake()):  # a canvas: the first frames of a video
            offset = _register(self.empty, f, self.margin, self.offset)  # or a shaken one
            if not self.shaken:  # judged against the unregistered background: does the camera shake?
                self.claims += offset != (0, 0)
                self.shaken = self.claims >= SHAKEN_CLAIMS and self.claims >= SHAKEN_SHARE * self.frames_seen
            if self.shaken:
                self.offset = offset
        m = self.margin
        y0, x0 = m + self.offset[0], m + self.offset[1]
        window = (slice(y0, y0 + h), slice(x0, x0 + w))
        scale = np.float32(1.0 / 255.0)
        out = (self.empty[window] * scale, self.recent[window] * scale)
        t = self.frames_seen
        if t < EMPTY_FRAMES:  # insert into the sorted buffer (one bubble pass), take the median
            s = self.sorted
            s[t] = _extend(frame, m, y0, x0)
            for i in range(t - 1, -1, -1):
                low = np.minimum(s[i], s[i + 1])
                np.maximum(s[i], s[i + 1], out=s[i + 1])
                s[i] = low
            n = t + 1
            if n % 2:
                self.empty = s[n // 2].astype(np.float32)
            else:
                self.empty = (s[n // 2 - 1].astype(np.float32) + s[n // 2]) * np.float32(0.5)
            if n == EMPTY_FRAMES:
                self.sorted = None  # not needed any more
        else:
            _toward(self.empty[window], f, EMPTY_STEP)
        _toward(self.recent[window], f, RECENT_STEP)
        self.frames_seen = t + 1
        if self.frames_seen == EMPTY_FRAMES and m and not self.shaken:  # a fixed camera: the canvas goes
            self.empty, self.recent, self.margin = self.empty[window].copy(), self.recent[window].copy(), 0
        return out

    def _may_shake(self) -> bool:
        """Whether the claims could still reach SHAKEN_CLAIMS and SHAKEN_SHARE within the first frames
        if this one and every later one claimed (else trying them changes nothing)."""
        t, claims = self.frames_seen, self.claims
        return any(
            claims + k + 1 >= max(SHAKEN_CLAIMS, SHAKEN_SHARE * (t + k)) for k in range(EMPTY_FRAMES - t)
        )


def _extend(image: np.ndarray, m: int, y0: int, x0: int) -> np.ndarray:
    """`image` placed at (y0, x0) on a canvas 2m larger per axis, its edges repeated over the rest."""
    return np.pad(image, ((y0, 2 * m - y0), (x0, 2 * m - x0), (0, 0)), mode="edge")


def _register(canvas: np.ndarray, frame: np.ndarray, m: int, previous: tuple[int, int]) -> tuple[int, int]:
    """The offset (dy, dx) of `frame` on the empty background's canvas (frame 0 at (0, 0)), |dy|, |dx| <= m.

    Every offset is tried on every s-th pixel (s: the shorter side / 64, rounded; sum of squared
    differences, `cv2.matchTemplate`); from the best of it, the previous offset and none, steps of one pixel
    descend the clipped colour difference, each channel's mean difference removed (every s-th row of the
    frame's inner part). The result is kept only if it fits `SHIFT_GAIN` better than no offset.
    """
    h, w = frame.shape[:2]
    s = max(1, round(min(h, w) / 64))
    rows = slice(m, h - m, s)  # the inner part of the frame, every s-th row: the robust cost's pixels
    inner = frame[rows, m : w - m]
    inner_mean = cv2.mean(inner)

    def cost(d: tuple[int, int]) -> float:
        y, x = 2 * m + d[0], 2 * m + d[1]
        ref = canvas[y : y + h - 2 * m : s, x : x + w - 2 * m]
        diff = cv2.absdiff(inner, cv2.add(ref, cv2.subtract(inner_mean, cv2.mean(ref))))  # per channel
        return sum(cv2.sumElems(cv2.threshold(diff, _CLIP, 0, cv2.THRESH_TRUNC)[1])[:3])

    small = [_every(a, s) for a in (canvas, frame)]
    mc = max(1, m // s)
    hc, wc = small[1].shape[:2]
    scores = cv2.matchTemplate(
        small[0], np.ascontiguousarray(small[1][mc : hc - mc, mc : wc - mc]), cv2.TM_SQDIFF
    )
    py, px = np.unravel_index(int(np.argmin(scores)), scores.shape)
    start = (int(np.clip((py - mc) * s - m, -m, m)), int(np.clip((px - mc) * s - m, -m, m)))
    costs = {d: cost(d) for d in {(0, 0), previous, start}}
    best = min(costs, key=lambda d: (costs[d], d))
    for _ in range(s + 1):  # descend by one pixel while it pays
        around = [(best[0] + j, best[1] + i) for j in (-1, 0, 1) for i in (-1, 0, 1)]
        for d in around:
            if d not in costs and max(abs(d[0]), abs(d[1])) <= m:
                costs[d] = cost(d)
        step = min((d for d in around if d in costs), key=lambda d: (costs[d], d))
        if step == best:
            break
        best = step
    return best if costs[best] < (1 - SHIFT_GAIN) * costs[(0, 0)] else (0, 0)


def _every(image: np.ndarray, s: int) -> np.ndarray:
    """image[::s, ::s] up to the last whole step (gathered by OpenCV: faster than numpy's strided copy)."""
    h, w = image.shape[0] // s, image.shape[1] // s
    return cv2.resize(image[: h * s, : w * s], (w, h), interpolation=cv2.INTER_NEAREST)


def _toward(estimate: np.ndarray, frame: np.ndarray, step: float) -> None:
    """estimate += clip(frame - estimate, -step, step), in place."""
    d = frame - estimate
    np.clip(d, -step, step, out=d)
    estimate += d
