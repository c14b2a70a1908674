"""MNIST framing of digit images in the forms users have (cvnets.runtime.framing), torch-free."""

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from cvnets.runtime.framing import frame_digit, light_ink, mnist_frame


def correlation(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.corrcoef(a.ravel(), b.ravel())[0, 1])


def on_page(digit: np.ndarray, scale: float, top: int, left: int, shape=(120, 160)) -> np.ndarray:
    """The digit (white on black) scaled up and drawn in dark ink on light paper at (top, left)."""
    side = round(digit.shape[0] * scale)
    big = np.asarray(Image.fromarray(digit).resize((side, side), Image.Resampling.BILINEAR))
    ink = np.zeros(shape, np.float32)
    ink[top : top + side, left : left + side] = np.clip(big, 0, 1)
    return 0.9 - 0.75 * ink


# Ten procedural digits, 0-9, as the generator of commit 1f121d6 drew them (`digit_sample(5, "test", i,
# style=Handwriting(proportions=False))`, i < 10), kept in tests/data/framing_digits.npy: these tests check
# the runtime's framing, so they stay on the inputs they were made on while the generator changes.
DIGITS = list(np.load(Path(__file__).parent / "data" / "framing_digits.npy"))


def test_framing_is_idempotent_and_keeps_mnist_digits_near_their_frame():
    for digit in DIGITS:
        framed = frame_digit(digit)
        assert framed.shape == (28, 28) and framed.dtype == np.float32
        assert correlation(framed, digit) > 0.8  # a rescale of at most ~15%: within training's spread
        assert correlation(frame_digit(framed), framed) > 0.95  # idempotent up to resampling


@pytest.mark.parametrize("form", ["inverted", "offcentre", "gradient", "vignette"])
def test_other_forms_frame_like_the_clean_digit(form):
    rng = np.random.default_rng(1)
    yy, xx = np.mgrid[0:120, 0:160]
    for digit in DIGITS:
        if form == "inverted":
            image = 1.0 - digit
        else:
            scale = rng.uniform(1.5, 3.0)
            side = round(28 * scale)
            image = on_page(digit, scale, int(rng.integers(0, 120 - side)), int(rng.integers(0, 160 - side)))
            if form == "gradient":  # a linear ramp of light, 35% to 100%, in a random direction
                angle = rng.uniform(0, 2 * np.pi)
                ramp = np.cos(angle) * xx + np.sin(angle) * yy
                image = image * (0.35 + 0.65 * (ramp - ramp.min()) / (ramp.max() - ramp.min()))
            elif form == "vignette":  # a lens: the corners 25% darker
                r2 = ((xx - 80) / 80) ** 2 + ((yy - 60) / 60) ** 2
                image = image * (1.0 - 0.125 * r2)
        assert correlation(frame_digit(image.astype(np.float32)), frame_digit(digit)) > 0.9, form


def test_framing_puts_the_digit_in_the_box_centred_by_mass():
    page = on_page(DIGITS[3], 2.5, 10, 90)
    framed = frame_digit(page)
    rows, cols = np.flatnonzero(framed.max(1) > 0.15), np.flatnonzero(framed.max(0) > 0.15)
    assert max(rows[-1] - rows[0], cols[-1] - cols[0]) + 1 in range(17, 23)  # the 20-px box, +-AA edge
    yy, xx = np.mgrid[0:28, 0:28]
    mass = framed.sum()
    assert abs((framed * yy).sum() / mass - 13.5) < 1 and abs((framed * xx).sum() / mass - 13.5) < 1


def test_small_specks_do_not_widen_the_box():
    page = on_page(DIGITS[1], 2.0, 30, 40)
    clean = frame_digit(page)
    page[5, 150] = page[110, 3] = 0.0  # two dark dust specks far from the digit
    assert correlation(frame_digit(page), clean) > 0.99


def test_blank_and_degenerate_images():
    assert not frame_digit(np.zeros((28, 28), np.float32)).any()
    assert not frame_digit(np.full((40, 30), 0.8, np.float32)).any()  # empty paper
    assert light_ink(np.zeros((5, 5), np.float32)).shape == (5, 5)
    assert mnist_frame(np.zeros((8, 8), np.float32), size=16, box=12).shape == (16, 16)
    with pytest.raises(ValueError, match="2-D"):
        frame_digit(np.zeros((3, 28, 28), np.float32))
