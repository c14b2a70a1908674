"""The whole life of a classifier through the real entry points: train -> export -> eval -> predict."""

import csv
import json
from pathlib import Path

import numpy as np
import onnx
import pytest
import torch
from helpers import SMOKE, metrics, run_entry
from PIL import Image


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("train")
    run_dir = root / "run"
    proc = run_entry("train.py", *SMOKE, f"hydra.run.dir={run_dir}", root=root)
    return root, run_dir, proc


def test_run_dir_layout(trained):
    _, run_dir, proc = trained
    for name in (
        "config.yaml",
        ".hydra/config.yaml",
        "checkpoints/best.ckpt",
        "checkpoints/last.ckpt",
        "model.onnx",
        "metrics.json",
        "logs/metrics.csv",
        "train_samples.png",
        "test_predictions.png",
        "confusion_matrix.png",
    ):
        assert (run_dir / name).is_file(), name
    assert str(run_dir) in proc.stdout  # the run says where its outputs are
    m = metrics(run_dir)
    assert 0.0 <= m["accuracy"] <= 1.0


def test_checkpoint_is_plain_data(trained):
    _, run_dir, _ = trained
    ckpt = torch.load(run_dir / "checkpoints/last.ckpt", weights_only=True)
    assert ckpt["hyper_parameters"]["class_names"] == [str(i) for i in range(10)]
    assert not list(run_dir.glob("checkpoints/.*tmp*"))


def test_onnx_metadata(trained):
    _, run_dir, _ = trained
    model = onnx.load(str(run_dir / "model.onnx"))
    meta = {p.key: p.value for p in model.metadata_props}
    assert meta["cvnets.task"] == "classification"
    assert json.loads(meta["cvnets.class_names"]) == [str(i) for i in range(10)]
    assert json.loads(meta["cvnets.input_size"]) == [28, 28]
    assert meta["cvnets.input_channels"] == "1"
    assert [o.name for o in model.graph.output] == ["logits", "probabilities"]


def test_eval_ckpt_and_onnx_agree(trained):
    root, run_dir, _ = trained
    results = {}
    for kind, path in (("ckpt", run_dir / "checkpoints/best.ckpt"), ("onnx", run_dir / "model.onnx")):
        out = root / f"eval_{kind}.json"
        proc = run_entry(
            "eval.py",
            *SMOKE,
            f"ckpt_path={path}",
            f"metrics_file={out}",
            f"hydra.run.dir={root}/e_{kind}",
            root=root,
        )
        assert "accuracy" in proc.stdout
        results[kind] = json.loads(out.read_text())
    assert results["ckpt"]["accuracy"] == results["onnx"]["accuracy"] == metrics(run_dir)["accuracy"]


def test_export_command(trained, tmp_path):
    root, run_dir, _ = trained
    out = tmp_path / "exported.onnx"
    run_entry("export.py", f"ckpt_path={run_dir / 'checkpoints/best.ckpt'}", f"output={out}", root=root)
    assert {p.key for p in onnx.load(str(out)).metadata_props} >= {"cvnets.task", "cvnets.class_names"}


def test_eval_on_image_folder(trained, tmp_path):
    """A folder whose classes are a subset of the model's is evaluated; an unknown class is an error."""
    root, run_dir, _ = trained
    from cvnets.data.synthetic.digits import digit_sample

    for i in range(12):
        image, label = digit_sample(7, "test", i)
        d = tmp_path / "digits" / str(label)
        d.mkdir(parents=True, exist_ok=True)
        Image.fromarray((image * 255).astype(np.uint8)).resize((40, 40)).convert("RGB").save(d / f"{i}.png")
    ok = run_entry(
        "eval.py",
        f"ckpt_path={run_dir / 'model.onnx'}",
        "data=folder",
        f"data.root={tmp_path / 'digits'}",
        f"hydra.run.dir={tmp_path}/e",
        root=root,
    )
    assert "accuracy" in ok.stdout
    scored = json.loads((tmp_path / "e" / "metrics.json").read_text())
    present = {str(digit_sample(7, "test", i)[1]) for i in range(12)}
    assert {f"accuracy_{c}" for c in present} <= set(scored)  # per class, for the classes the folder has
    assert (tmp_path / "e" / "confusion_matrix.png").is_file()
    (tmp_path / "digits" / "cat").mkdir()
    Image.new("L", (28, 28)).save(tmp_path / "digits" / "cat" / "x.png")
    bad = run_entry(
        "eval.py",
        f"ckpt_path={run_dir / 'model.onnx'}",
        "data=folder",
        f"data.root={tmp_path / 'digits'}",
        f"hydra.run.dir={tmp_path}/e2",
        root=root,
        check=False,
    )
    assert bad.returncode == 2 and "cat" in bad.stderr and "Traceback" not in bad.stderr


def test_predict_from_onnx(trained, tmp_path):
    root, run_dir, _ = trained
    from cvnets.data.synthetic.digits import digit_sample

    for i in range(3):
        image, _ = digit_sample(0, "test", i)
        Image.fromarray((image * 255).astype(np.uint8)).save(tmp_path / f"d{i}.png")
    (tmp_path / "broken.png").write_bytes(b"not an image")
    proc = run_entry(
        "predict.py",
        f"ckpt_path={run_dir / 'model.onnx'}",
        f"input={tmp_path}",
        f"hydra.run.dir={tmp_path}/p",
        root=root,
        check=False,
    )
    assert proc.returncode == 1
    assert "broken.png" in proc.stdout + proc.stderr
    assert sum(f"d{i}.png" in proc.stdout for i in range(3)) == 3


def test_sweep_runs_each_job_in_its_own_dir(tmp_path):
    sweep = tmp_path / "sweep"
    run_entry(
        "train.py",
        "-m",
        "model=lenet,resnet",
        *SMOKE,
        "export=false",
        f"hydra.sweep.dir={sweep}",
        root=tmp_path,
    )
    for job, target in (("0", "LeNet"), ("1", "ResNet")):
        assert (sweep / job / "metrics.json").is_file()
        assert target in (sweep / job / "config.yaml").read_text()


def test_overfit_debug_overlay_memorizes(tmp_path):
    run_entry(
        "train.py",
        "debug=overfit",
        "trainer.max_epochs=12",
        "module.label_smoothing=0",  # hard targets: memorizing then drives the loss to 0
        "export=false",
        "test=false",
        f"hydra.run.dir={tmp_path}/run",
        root=tmp_path,
    )

    lines = (tmp_path / "run/logs/metrics.csv").read_text().splitlines()
    rows = [r for r in csv.DictReader(lines) if r.get("train/accuracy")]
    assert float(rows[-1]["train/accuracy"]) == 1.0 and float(rows[-1]["train/loss_epoch"]) < 0.05


LIGHT = 0.4 + 0.6 * np.mgrid[0:90, 0:120][1] / 119.0  # a page lit from the right, 40% to 100%


def on_page(digit: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The digit (white on black) scaled to 40-70 px, in dark ink at a random place on a 90x120 page."""
    side = int(rng.integers(40, 70))
    big = np.asarray(Image.fromarray(digit).resize((side, side), Image.Resampling.BILINEAR))
    page = np.full((90, 120), 0.85, np.float32)
    top, left = int(rng.integers(0, 90 - side)), int(rng.integers(0, 120 - side))
    page[top : top + side, left : left + side] -= 0.7 * np.clip(big, 0, 1)
    return page


def test_predict_frames_digits_in_the_forms_users_have(trained, tmp_path):
    """A digit model's ONNX file says `digit` framing; predict.py reads dark ink on light paper, a small
    digit off-centre on a page and an unevenly lit page as it reads the MNIST-framed digit."""
    root, run_dir, _ = trained
    from cvnets.data.synthetic.digits import digit_sample
    from cvnets.runtime import load_model

    model = load_model(run_dir / "model.onnx")
    assert model.info.framing == "digit"
    rng = np.random.default_rng(0)
    forms = {"clean": [], "inverted": [], "page": [], "lit": []}
    for i in range(10):
        digit = digit_sample(11, "test", i)[0]
        page = on_page(digit, rng)
        for name, image in zip(forms, (digit, 1 - digit, page, page * LIGHT), strict=True):
            folder = tmp_path / name
            folder.mkdir(exist_ok=True)
            Image.fromarray((np.clip(image, 0, 1) * 255).round().astype(np.uint8)).save(folder / f"{i}.png")
            forms[name].append(folder / f"{i}.png")
    classes = {}
    for name in forms:
        proc = run_entry(
            "predict.py",
            f"ckpt_path={run_dir / 'model.onnx'}",
            f"input={tmp_path / name}",
            f"hydra.run.dir={tmp_path}/p_{name}",
            root=root,
        )
        rows = sorted(line.split("\t") for line in proc.stdout.splitlines() if "\t" in line)
        assert [Path(r[0]).name for r in rows] == sorted(p.name for p in forms[name]), proc.stdout
        classes[name] = [r[1] for r in rows]
    for name in ("inverted", "page", "lit"):
        agree = np.mean(np.array(classes[name]) == np.array(classes["clean"]))
        assert agree >= 0.8, (name, classes[name], classes["clean"])


def test_eval_reads_a_digit_folder_as_predict_does(trained, tmp_path):
    """eval.py frames the images of a folder the way the scored model's predict.py does (a digit model:
    like MNIST), from the .onnx file and from the .ckpt alike: dark digits off-centre on lit pages score
    exactly what predict.py's classes say."""
    root, run_dir, _ = trained
    from cvnets.data.synthetic.digits import digit_sample

    rng = np.random.default_rng(3)
    files = {}
    for i in range(20):
        digit, label = digit_sample(13, "test", i)
        folder = tmp_path / "pages" / str(label)
        folder.mkdir(parents=True, exist_ok=True)
        image = np.clip(on_page(digit, rng) * LIGHT, 0, 1)
        Image.fromarray((image * 255).round().astype(np.uint8)).save(folder / f"{i}.png")
        files[f"{i}.png"] = str(label)
    proc = run_entry(
        "predict.py",
        f"ckpt_path={run_dir / 'model.onnx'}",
        f"input={tmp_path / 'pages'}/*/*.png",
        f"hydra.run.dir={tmp_path}/p",
        root=root,
    )
    rows = [line.split("\t") for line in proc.stdout.splitlines() if "\t" in line]
    assert sorted(Path(r[0]).name for r in rows) == sorted(files)
    predicted = np.mean([r[1] == files[Path(r[0]).name] for r in rows])
    for ckpt in (run_dir / "model.onnx", run_dir / "checkpoints" / "best.ckpt"):
        run_entry(
            "eval.py",
            f"ckpt_path={ckpt}",
            "data=folder",
            f"data.root={tmp_path / 'pages'}",
            f"hydra.run.dir={tmp_path}/e_{ckpt.suffix[1:]}",
            root=root,
        )
        scored = json.loads((tmp_path / f"e_{ckpt.suffix[1:]}" / "metrics.json").read_text())
        assert scored["accuracy"] == pytest.approx(predicted, abs=1e-6), ckpt.name
