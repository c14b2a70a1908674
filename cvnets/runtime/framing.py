"""MNIST framing for digit images in the forms users have: ink of either polarity, anywhere, uneven light.

MNIST's own recipe (LeCun et al. 1998): the digit's bounding box scaled to fit a 20x20 box (aspect kept,
anti-aliased), then placed in 28x28 with its centre of mass at the centre. Before that, for inputs that are
not already MNIST-like, `frame_digit`:

1. makes the ink light on dark: the paper is the majority of the pixels, so a plane fitted to all of
   them (trimmed both ways) is the paper, and the ink is the longer tail of what differs from it;
2. flattens uneven light: a smooth surface is fitted to the paper (the pixels near the last fit,
   refitted a few times); light paper is divided by it (light multiplies what the paper reflects), a
   dark ground has it subtracted; the ink is rescaled to a peak of 1;
3. finds the digit: the connected ink components (above 15% of the ink's peak) that are not small specks
   next to the largest one, and their bounding box.

An image that is already MNIST-framed comes back close to itself (within the spread of digit sizes
that MNIST and the procedural digits have), and framing twice changes nothing but resampling.
"""

import math

import numpy as np
from PIL import Image

FIELD, BOX = 28, 20  # MNIST: 28x28 images, the digit scaled into a 20x20 box
FRAMINGS = ("resize", "digit")  # how a classifier's input is made from an image: resized, or like MNIST


def frame_digit(gray: np.ndarray, size: int = FIELD, box: int = BOX) -> np.ndarray:
    """float32 (H, W) in [0, 1], any polarity and light -> float32 (size, size), light ink on black."""
    return mnist_frame(light_ink(gray), size, box)


def light_ink(gray: np.ndarray) -> np.ndarray:
    """Steps 1 and 2: float32 (H, W) -> the ink, light on a black, flat background, peak 1."""
    g = np.asarray(gray, dtype=np.float32)
    if g.ndim != 2 or min(g.shape) < 2:
        raise ValueError(f"a digit image must be 2-D and at least 2x2 pixels, got shape {g.shape}")
    residual = g - _paper(g, one_sided=False)  # the paper, either polarity: the majority of the pixels
    lo, hi = np.percentile(residual, [0.5, 99.5])
    if -lo > hi:  # the ink is the dark tail: dark ink on light paper, lit by light that multiplies
        paper = 1.0 - _paper(1.0 - g, curved=True)  # refit, the ink (below the paper) left out
        ink = 1.0 - g / np.maximum(paper, 0.05)  # divide the light out: what the paper reflects is 1
    else:  # light ink on a dark ground (MNIST's way): the ground's level is subtracted
        ink = g - _paper(g)
    peak = float(np.percentile(ink, 99.9))
    return np.clip(ink / peak, 0.0, 1.0) if peak > 1e-3 else np.zeros_like(g)


def mnist_frame(ink: np.ndarray, size: int = FIELD, box: int = BOX, threshold: float = 0.15) -> np.ndarray:
    """Step 3 and MNIST's recipe: light ink on black (H, W) -> its digit in a box, centred by mass.

    The digit is the ink at or above `threshold` x its peak (small specks left out); its bounding box is
    scaled to `box` pixels on its longer side, and the faint edge around it comes along.
    """
    ink = np.asarray(ink, dtype=np.float32)
    peak = float(ink.max())
    if peak <= 0:  # a blank image: nothing to frame
        return np.zeros((size, size), np.float32)
    y0, y1, x0, x1 = _digit_box(ink >= threshold * peak)
    scale = box / max(y1 - y0, x1 - x0)
    m = max(1, math.ceil(1.5 / scale))  # ~1.5 output pixels of faint edge around the box
    y0, x0 = max(0, y0 - m), max(0, x0 - m)
    digit = ink[y0 : y1 + m, x0 : x1 + m]
    h, w = digit.shape
    digit = _resize(digit, max(1, round(h * scale)), max(1, round(w * scale)))
    return _place(digit, size)


def _paper(g: np.ndarray, rounds: int = 4, one_sided: bool = True, curved: bool = False) -> np.ndarray:
    """The background light as a plane (or, `curved`, a quadratic surface) fitted to the paper's pixels.

    Each round refits to the pixels near the last fit: within 3 sigma (robust) below and above it, or,
    `one_sided`, any amount below and 3 sigma above (ink is known to lie above the paper). `curved`
    (a page lit by a lamp or seen through a lens) adds two quadratic rounds on the paper the plane
    found, never on all pixels, so the surface cannot bend into a big digit's ring (a 0) from the start.
    """
    h, w = g.shape
    step = max(1, max(h, w) // 64)  # fit on a subsample: the surface is smooth
    ys, xs = np.mgrid[0:h:step, 0:w:step]
    sample = g[::step, ::step].ravel()
    y, x = (ys.ravel() / h - 0.5), (xs.ravel() / w - 0.5)
    basis = np.stack([np.ones_like(x), x, y, x * x, x * y, y * y], 1)
    paper = np.ones(len(sample), bool)
    terms = 3
    coef = np.zeros(6)
    for k in range(rounds + (2 if curved else 0)):
        terms = 6 if k >= rounds else 3
        if paper.sum() < terms:
            break
        coef[:] = 0
        coef[:terms], *_ = np.linalg.lstsq(basis[paper, :terms], sample[paper], rcond=None)
        residual = sample - basis @ coef
        spread = 1.4826 * np.median(np.abs(residual[paper] - np.median(residual[paper]))) + 1e-3
        centre = np.median(residual[paper])
        paper = residual - centre < 3 * spread
        if not one_sided:
            paper &= residual - centre > -3 * spread
    yy, xx = np.mgrid[0:h, 0:w]
    y, x = yy / h - 0.5, xx / w - 0.5
    terms = [np.ones_like(x), x, y, x * x, x * y, y * y]
    return sum(c * t for c, t in zip(coef, terms, strict=True)).astype(np.float32)


def _digit_box(mask: np.ndarray) -> tuple[int, int, int, int]:
    """(y0, y1, x0, x1) around the ink components that matter: all but specks far smaller than the largest."""
    import cv2

    n, _, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if n <= 1:
        return 0, mask.shape[0], 0, mask.shape[1]
    areas = stats[1:, cv2.CC_STAT_AREA]
    keep = np.flatnonzero(areas >= 0.1 * areas.max()) + 1
    x0 = int(stats[keep, cv2.CC_STAT_LEFT].min())
    y0 = int(stats[keep, cv2.CC_STAT_TOP].min())
    x1 = int((stats[keep, cv2.CC_STAT_LEFT] + stats[keep, cv2.CC_STAT_WIDTH]).max())
    y1 = int((stats[keep, cv2.CC_STAT_TOP] + stats[keep, cv2.CC_STAT_HEIGHT]).max())
    return y0, y1, x0, x1


def _resize(a: np.ndarray, h: int, w: int) -> np.ndarray:
    """Anti-aliased bilinear resize of a float image (Pillow's 'F' mode keeps full precision)."""
    if a.shape == (h, w):
        return a.astype(np.float32)
    image = Image.fromarray(a.astype(np.float32)).resize((w, h), Image.Resampling.BILINEAR)
    return np.clip(np.asarray(image, dtype=np.float32), 0.0, 1.0)


def _place(digit: np.ndarray, size: int) -> np.ndarray:
    """`digit` on a black size x size field, its centre of mass at the centre (kept inside the field)."""
    h, w = digit.shape
    mass = float(digit.sum())
    cy = float((digit.sum(1) * np.arange(h)).sum() / mass) if mass > 0 else (h - 1) / 2
    cx = float((digit.sum(0) * np.arange(w)).sum() / mass) if mass > 0 else (w - 1) / 2
    top = int(np.clip(round((size - 1) / 2 - cy), 0, size - h))
    left = int(np.clip(round((size - 1) / 2 - cx), 0, size - w))
    out = np.zeros((size, size), np.float32)
    out[top : top + h, left : left + w] = digit
    return out
