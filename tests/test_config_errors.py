"""Bad configuration fails before training, with one line naming the key and what is valid."""

import pytest
from helpers import SMOKE, run_entry

CASES = {
    "unknown task": (
        ("task=nope",),
        ("Could not find 'task/nope'\n\nAvailable options in 'task':\n", "\tbgs\n", "\tclassification\n"),
    ),
    "unknown model": (("model=nope",), ("Available options in 'model':\n", "\tlenet\n", "\tresnet\n")),
    "batch size 0": (("data.batch_size=0",), "error: data.batch_size must be a positive integer, got 0"),
    "negative lr": (("module.optimizer.lr=-1",), "error: module.optimizer.lr must be a number >= 0, got -1"),
    "image too small for model": (
        ("data.image_size=12",),
        "error: data.image_size 12x12 is too small for model",
    ),
    "missing data root": (
        ("data=folder", "data.root=/does/not/exist"),
        "error: data.root '/does/not/exist' does",
    ),
    "missing checkpoint": (("ckpt_path=/no/such.ckpt",), "error: ckpt_path '/no/such.ckpt' does not exist"),
    "unknown handwriting knob": (
        ("+data.handwriting.slnat=false",),
        ("error: data.handwriting: unknown keys ['slnat']; valid: styles, slant,",),
    ),
    "bad pen widths": (
        ("data.handwriting.min_width=2",),
        "error: data.handwriting: need 0 < min_width <= max_width, got 2",
    ),
    "unknown framing": (("module.framing=crop",), "error: module.framing must be one of resize, digit"),
    "negative bgs envelope radius": (
        ("task=bgs", "module.envelope_radius=-1"),
        (
            "error: module.envelope_radius must be a whole number of pixels >= 0 (0: no envelope channel)",
            "got -1",
        ),
    ),
    "flow refinement scale": (
        ("task=flow", "module.refine.scales=[3,1]"),
        "error: module.refine {'scales': [3, 1], 'iters': 2,",
    ),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_config(case, tmp_path):
    overrides, expected = CASES[case]
    proc = run_entry(
        "train.py", *SMOKE, *overrides, f"hydra.run.dir={tmp_path}/run", root=tmp_path, check=False
    )
    assert proc.returncode != 0
    for part in (expected,) if isinstance(expected, str) else expected:
        assert part in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "run" / "checkpoints").exists()  # nothing trained


def test_non_finite_loss_stops_training(tmp_path):
    proc = run_entry(
        "train.py",
        *SMOKE,
        "module.optimizer.lr=1e30",
        "module.scheduler=null",
        f"hydra.run.dir={tmp_path}/run",
        root=tmp_path,
        check=False,
    )
    assert proc.returncode == 2
    assert "loss became" in proc.stderr and "Traceback" not in proc.stderr


def test_a_used_run_dir_is_not_silently_resumed(tmp_path):
    run_entry("train.py", *SMOKE, "export=false", f"hydra.run.dir={tmp_path}/run", root=tmp_path)
    again = run_entry("train.py", *SMOKE, f"hydra.run.dir={tmp_path}/run", root=tmp_path, check=False)
    assert (
        again.returncode == 2 and "already has checkpoints" in again.stderr and "ckpt_path=" in again.stderr
    )
