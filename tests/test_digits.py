"""Tests of the procedural MNIST-style digit generator: determinism, format, balance and plausibility."""

import subprocess
import sys

import numpy as np
import pytest

from cvnets.data.synthetic import sample_rng
from cvnets.data.synthetic.digits import CLASS_NAMES, IMAGE_SIZE, digit_sample, render_digit


def test_constants():
    assert CLASS_NAMES == tuple(str(i) for i in range(10))
    assert IMAGE_SIZE == 28


def test_deterministic_and_index_dependent():
    a, la = digit_sample(7, "train", 123)
    b, lb = digit_sample(7, "train", 123)
    assert la == lb and np.array_equal(a, b)
    c, _ = digit_sample(7, "train", 133)  # same label, different index
    assert not np.array_equal(a, c)
    d, _ = digit_sample(8, "train", 123)  # different seed
    assert not np.array_equal(a, d)


def test_deterministic_across_processes():
    code = (
        "from cvnets.data.synthetic.digits import digit_sample;"
        "import hashlib; print(hashlib.sha256(digit_sample(3, 'val', 4567)[0].tobytes()).hexdigest())"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    import hashlib

    assert out.strip() == hashlib.sha256(digit_sample(3, "val", 4567)[0].tobytes()).hexdigest()


def test_splits_differ():
    imgs = [digit_sample(0, split, 42)[0] for split in ("train", "val", "test")]
    assert not np.array_equal(imgs[0], imgs[1])
    assert not np.array_equal(imgs[0], imgs[2])
    assert not np.array_equal(imgs[1], imgs[2])


@pytest.mark.parametrize("size", [28, 32])
def test_shape_dtype_range(size):
    for i in range(50):
        img, label = digit_sample(1, "train", i, size=size)
        assert img.shape == (size, size) and img.dtype == np.float32
        assert 0.0 <= img.min() and img.max() <= 1.0
        assert label == i % 10


def test_labels_exactly_balanced():
    labels = [digit_sample(0, "test", i)[1] for i in range(200)]
    assert np.bincount(labels, minlength=10).tolist() == [20] * 10


def test_render_digit_uses_given_stream():
    a = render_digit(sample_rng(0, "train", 5), 5)
    b = render_digit(sample_rng(0, "train", 5), 5)
    assert np.array_equal(a, b)
    for bad in (-1, 10):
        with pytest.raises(ValueError):
            render_digit(sample_rng(0, "train", 5), bad)


def test_ink_plausible_per_class():
    """Each class has ink mass in an MNIST-like range; images are neither empty nor saturated."""
    yy, xx = np.mgrid[:IMAGE_SIZE, :IMAGE_SIZE]
    for label in range(10):
        imgs = np.stack([digit_sample(2, "train", i * 10 + label)[0] for i in range(40)])
        mass = imgs.sum(axis=(1, 2))
        assert mass.min() > 15 and mass.max() < 350, (label, mass.min(), mass.max())
        assert 40 < np.median(mass) < 200, (label, np.median(mass))  # MNIST: ~100 on average
        assert imgs.max(axis=(1, 2)).min() > 0.7  # stroke core near 1
        ink_frac = (imgs > 0.5).mean(axis=(1, 2))
        assert ink_frac.min() > 0.02 and ink_frac.max() < 0.4  # not empty, not saturated
        assert np.median(imgs) < 0.05  # background near 0
        # centred by centre of mass, like MNIST
        com_y = (imgs * yy).sum(axis=(1, 2)) / mass
        com_x = (imgs * xx).sum(axis=(1, 2)) / mass
        assert np.abs(com_y - 13.5).max() < 2.5 and np.abs(com_x - 13.5).max() < 2.5
        # the digit stays inside the frame: the border rows/columns are (nearly) empty
        border = np.concatenate([imgs[:, 0], imgs[:, -1], imgs[:, :, 0], imgs[:, :, -1]], axis=1)
        assert border.max() < 0.35


def test_each_handwriting_switch_changes_the_digits():
    """Every source of variety (the ablation's knobs) has an effect; switching it off stays deterministic."""
    from cvnets.data.synthetic.digits import Handwriting

    base = [digit_sample(3, "train", i)[0] for i in range(20)]
    for change in (
        {"styles": False},
        {"slant": False},
        {"elastic": False},
        {"pressure": False},
        {"proportions": False},
        {"max_width": 0.6},
        {"lowres": 0.0},
        {"framing": False},
    ):
        style = Handwriting(**change)
        images = [digit_sample(3, "train", i, style=style)[0] for i in range(20)]
        assert any(not np.array_equal(a, b) for a, b in zip(images, base, strict=True)), change
        again = digit_sample(3, "train", 7, style=style)[0]
        assert np.array_equal(again, images[7]), change


def test_coarse_scans_blur_without_losing_the_ink():
    from cvnets.data.synthetic.digits import Handwriting

    sharp = Handwriting(lowres=0.0)
    coarse = Handwriting(lowres=1.0)
    for i in range(10):
        a, b = digit_sample(4, "test", i, style=sharp)[0], digit_sample(4, "test", i, style=coarse)[0]
        assert b.max() > 0.8  # the scanner's contrast restores the peak
        # fewer sharp edges: the mean gradient magnitude drops
        assert np.abs(np.diff(b, axis=1)).mean() < np.abs(np.diff(a, axis=1)).mean()


def test_digits_dataset_rejects_bad_handwriting():
    from cvnets.data.classification import DigitsDataset
    from cvnets.errors import ConfigError

    with pytest.raises(ConfigError, match=r"unknown keys \['bold'\]; valid: styles"):
        DigitsDataset(10, handwriting={"bold": True})
    with pytest.raises(ConfigError, match="lowres is a share"):
        DigitsDataset(10, handwriting={"lowres": 2})
