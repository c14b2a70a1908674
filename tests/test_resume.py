"""Same seed, same metrics; a run resumed from a checkpoint it left ends exactly like an uninterrupted one."""

import pytest
from helpers import SMOKE, metrics, run_entry

# Two epochs of 4 batches. Extra checkpoints after every epoch and at step 6 (mid-epoch 2) stand in for
# what a crash would leave on disk.
TWO_EPOCHS = (*SMOKE, "trainer.max_epochs=2")
KEEP = "save_top_k=-1", "auto_insert_metric_name=false"
EXTRA_CKPTS = (
    *(f"+callbacks.epoch_ckpt.{k}" for k in (*KEEP, "filename='epoch{epoch}'")),
    "+callbacks.epoch_ckpt._target_=lightning.pytorch.callbacks.ModelCheckpoint",
    *(f"+callbacks.step_ckpt.{k}" for k in (*KEEP, "filename='step{step}'", "every_n_train_steps=6")),
    "+callbacks.step_ckpt._target_=lightning.pytorch.callbacks.ModelCheckpoint",
)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted run in the default run dir (outputs/classification/<date>_<time>/)."""
    root = tmp_path_factory.mktemp("resume")
    dirs = (f"+callbacks.epoch_ckpt.dirpath={root}/extra", f"+callbacks.step_ckpt.dirpath={root}/extra")
    run_entry("train.py", *TWO_EPOCHS, *EXTRA_CKPTS, *dirs, root=root)
    (run_dir,) = (root / "outputs" / "classification").iterdir()
    return root, metrics(run_dir)


def test_same_seed_same_metrics(reference):
    root, full = reference
    run_entry("train.py", *TWO_EPOCHS, f"hydra.run.dir={root}/again", root=root)
    assert metrics(root / "again") == full


@pytest.mark.parametrize("name", ["epoch0", "step6"], ids=["epoch-boundary", "mid-epoch"])
def test_resume_from_checkpoint(reference, name):
    """epoch0: after epoch 1 and its validation; step6: 2 of epoch 2's 4 batches done."""
    root, full = reference
    ckpt = root / "extra" / f"{name}.ckpt"
    run_entry("train.py", *TWO_EPOCHS, f"ckpt_path={ckpt}", f"hydra.run.dir={root}/{name}", root=root)
    assert metrics(root / name) == full


def test_resume_last_finds_newest_run(reference):
    root, full = reference
    proc = run_entry("train.py", *TWO_EPOCHS, "ckpt_path=last", f"hydra.run.dir={root}/last", root=root)
    assert (
        "/outputs/classification/" in proc.stderr + proc.stdout and "last.ckpt" in proc.stderr + proc.stdout
    )
    assert metrics(root / "last") == full


def test_resume_after_sigterm(reference):
    """A killed run saves checkpoints/interrupted.ckpt and says how to resume; resuming ends identically."""
    root, full = reference
    kill = ("+callbacks.kill._target_=tests.helpers.SigtermAtStep", "+callbacks.kill.step=5")
    proc = run_entry("train.py", *TWO_EPOCHS, *kill, f"hydra.run.dir={root}/killed", root=root, check=False)
    saved = root / "killed/checkpoints/interrupted.ckpt"
    assert proc.returncode != 0 and saved.is_file()
    assert f"ckpt_path={saved}" in proc.stderr
    assert not (root / "killed/metrics.json").exists()
    run_entry("train.py", *TWO_EPOCHS, f"ckpt_path={saved}", f"hydra.run.dir={root}/after_kill", root=root)
    assert metrics(root / "after_kill") == full
