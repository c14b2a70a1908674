"""Background subtraction through the real entry points: train -> export -> eval (.ckpt, .onnx, a classical
method, a CDnet folder) -> predict on a frame folder and a video file."""

import csv
import json
import math

import numpy as np
import onnx
import pytest
from helpers import SMOKE, metrics, run_entry
from PIL import Image

from cvnets.runtime import load_model
from cvnets.runtime.video import FrameWriter, read_frames

DATA = (
    "task=bgs",
    "data.image_size=[48,64]",
    "data.train.size=8",
    "data.train.progressive=[[4,[32,48]]]",  # the first 4 clips smaller, as the default trains
    "data.val.size=2",
    "data.test.size=2",
    "data.video.frames=20",
    "data.video.warmup=6",
    "data.samples_per_clip=4",
)
TINY = (*DATA, *SMOKE)
pytestmark = pytest.mark.slow
CDNET_METRICS = {"recall", "specificity", "fpr", "fnr", "pwc", "precision", "f_measure", "mcc"}


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("bgs")
    run_dir = root / "run"
    run_entry("train.py", *TINY, f"hydra.run.dir={run_dir}", root=root)
    return root, run_dir


@pytest.fixture(scope="module")
def cdnet_folder(trained):
    root, _ = trained
    out = root / "cdnet"
    run_entry("make_dataset.py", *DATA, f"out={out}", "n=2", "split=test", root=root)
    return out


def test_run_dir_and_metrics(trained):
    _, run_dir = trained
    for name in (
        "checkpoints/best.ckpt",
        "checkpoints/last.ckpt",
        "model.onnx",
        "test_predictions.png",
        "videos.csv",
    ):
        assert (run_dir / name).is_file(), name
    m = metrics(run_dir)
    assert CDNET_METRICS <= set(m) and "f_measure_baseline" in m and "f_measure_dynamicBackground" in m
    assert m["fps"] > 0


def test_onnx_graph_takes_named_inputs(trained):
    _, run_dir = trained
    graph = onnx.load(str(run_dir / "model.onnx"))
    assert [i.name for i in graph.graph.input] == ["frame", "empty_background", "recent_background"]
    assert [o.name for o in graph.graph.output] == ["logits", "probability", "mask"]
    meta = {p.key: p.value for p in graph.metadata_props}
    assert meta["cvnets.task"] == "bgs" and int(meta["cvnets.size_multiple"]) >= 1
    # the graph is the fast rewrite (StackedInputs.for_export): the linear inputs folded into the first
    # conv, 14 channels where training stacks 17, and no ReduceMax / ReduceSum over the colour channels
    weights = {t.name: tuple(t.dims) for t in graph.graph.initializer}
    first_conv = next(n for n in graph.graph.node if n.op_type == "Conv")
    assert weights[first_conv.input[1]][1] == 14
    assert not {"ReduceMax", "ReduceSum"} & {n.op_type for n in graph.graph.node}


def _eval(root, name, *overrides, base=TINY):
    out = root / f"{name}.json"
    run_entry(
        "eval.py", *base, f"metrics_file={out}", f"hydra.run.dir={root}/e_{name}", *overrides, root=root
    )
    return json.loads(out.read_text())


def test_eval_ckpt_onnx_and_a_classical_method_on_the_same_frames(trained):
    root, run_dir = trained
    ckpt = _eval(root, "ckpt", f"ckpt_path={run_dir}/checkpoints/best.ckpt")
    onnx_m = _eval(root, "onnx", f"ckpt_path={run_dir}/model.onnx")
    trained_m = metrics(run_dir)
    for key in CDNET_METRICS:
        for got in (ckpt[key], onnx_m[key]):
            assert got == pytest.approx(trained_m[key], abs=1e-4, nan_ok=True), key
    median = _eval(root, "median", "method=median")
    assert CDNET_METRICS <= set(median) and median["fps"] > 0
    assert median["f_measure"] != ckpt["f_measure"]
    for name, m in (("ckpt", ckpt), ("median", median)):  # videos.csv: the rows the categories average
        rows = _videos(root / f"e_{name}")
        assert [r["video"] for r in rows] == ["baseline0000", "dynamicBackground0001"]
        for row in rows:
            assert int(row["tp"]) + int(row["fn"]) > 0 and row["category"] in row["video"]
            f = float(row["f_measure"])
            assert f == pytest.approx(m[f"f_measure_{row['category']}"], abs=1e-6)
            assert f == pytest.approx(
                2 * int(row["tp"]) / (2 * int(row["tp"]) + int(row["fp"]) + int(row["fn"]))
            )


def _videos(run_dir):
    with (run_dir / "videos.csv").open() as f:
        return list(csv.DictReader(f))


def test_eval_on_a_cdnet_folder(trained, cdnet_folder):
    root, run_dir = trained
    assert (cdnet_folder / "baseline" / "baseline0000" / "temporalROI.txt").read_text().split() == ["7", "20"]
    folder = ("task=bgs", *SMOKE, "data=cdnet", f"data.root={cdnet_folder}")
    whole = "trainer.limit_test_batches=1.0"  # every frame of both videos (debug=smoke stops at 2 batches)
    onnx_m = _eval(root, "cdnet_onnx", f"ckpt_path={run_dir}/model.onnx", whole, base=folder)
    vibe = _eval(root, "cdnet_vibe", "method=vibe", base=folder)
    assert {"f_measure_baseline", "f_measure_dynamicBackground"} <= set(onnx_m) & set(vibe)
    assert 0 <= vibe["f_measure"] <= 1
    rows = _videos(root / "e_cdnet_onnx")  # a CDnet folder's videos by <category>/<video>
    assert [r["video"] for r in rows] == ["baseline/baseline0000", "dynamicBackground/dynamicBackground0001"]
    assert all(not math.isnan(float(r["f_measure"])) for r in rows)


def test_cdnet_folder_errors(trained, tmp_path):
    root, run_dir = trained
    video = tmp_path / "cat" / "vid"
    (video / "input").mkdir(parents=True)
    for i in range(1, 4):
        Image.new("RGB", (32, 24)).save(video / "input" / f"in{i:06d}.jpg")
    args = ("eval.py", "task=bgs", f"ckpt_path={run_dir}/model.onnx", "data=cdnet", f"data.root={tmp_path}")
    proc = run_entry(*args, f"hydra.run.dir={root}/e_err", root=root, check=False)
    assert proc.returncode == 2 and "groundtruth" in proc.stderr and "vid" in proc.stderr
    (video / "groundtruth").mkdir()
    Image.new("L", (32, 24)).save(video / "groundtruth" / "gt000001.png")
    (video / "temporalROI.txt").write_text("2 x\n")
    proc = run_entry(*args, f"hydra.run.dir={root}/e_err2", root=root, check=False)
    assert proc.returncode == 2 and "temporalROI.txt" in proc.stderr


def test_classical_method_needs_no_checkpoint_and_is_checked(trained):
    root, _ = trained
    proc = run_entry("eval.py", *TINY, "method=nope", f"hydra.run.dir={root}/e_nope", root=root, check=False)
    assert proc.returncode == 2 and "mog2" in proc.stderr and "nope" in proc.stderr
    proc = run_entry(
        "eval.py", "method=mog2", f"hydra.run.dir={root}/e_cls", root=root, check=False
    )  # classification has no classical methods
    assert proc.returncode == 2 and "no classical methods" in proc.stderr


def test_scene_specific_patch_cnn_through_eval(trained):
    root, _ = trained
    few = ("+method_params.train_frames=2", "+method_params.stride=1", "+method_params.steps=5")
    scene = _eval(root, "patch_cnn", "method=patch_cnn", *few)
    assert CDNET_METRICS <= set(scene) and scene["fps"] > 0
    proc = run_entry(
        "eval.py",
        *TINY,
        "method=patch_cnn",
        "+method_params.epochs=3",
        f"hydra.run.dir={root}/e_pc",
        root=root,
        check=False,
    )
    assert (
        proc.returncode == 2
        and "patch_cnn parameters must be among" in proc.stderr
        and "epochs" in proc.stderr
    )


def test_predict_on_a_frame_folder_and_a_video(trained, cdnet_folder, tmp_path):
    root, run_dir = trained
    frames_dir = cdnet_folder / "dynamicBackground" / "dynamicBackground0001" / "input"
    out = tmp_path / "folder"
    proc = run_entry(
        "predict.py",
        f"ckpt_path={run_dir}/model.onnx",
        f"input={frames_dir}",
        f"hydra.run.dir={out}",
        root=root,
    )
    assert "frames/s" in proc.stdout
    masks = sorted((out / "predictions").glob("bin*.png"))
    assert len(masks) == 20 and masks[0].name == "bin000001.png"
    mask = np.asarray(Image.open(masks[-1]))
    assert mask.shape == (48, 64) and set(np.unique(mask).tolist()) <= {0, 255}
    assert len(list(read_frames(out / "predictions" / "overlay.gif"))) == 20
    report = json.loads((out / "predictions.json").read_text())
    assert report["task"] == "bgs" and len(report["predictions"]) == 20

    # The same frames as an mp4 at another size (any size: padded to the model's multiple, cropped back).
    video = tmp_path / "clip.mp4"
    with FrameWriter(video, 10) as writer:
        for _, frame in read_frames(frames_dir):
            writer.write(np.asarray(Image.fromarray(frame).resize((70, 50))))
    out2 = tmp_path / "video"
    run_entry(
        "predict.py", f"ckpt_path={run_dir}/model.onnx", f"input={video}", f"hydra.run.dir={out2}", root=root
    )
    assert len(list((out2 / "predictions").glob("bin*.png"))) == 20
    assert np.asarray(Image.open(out2 / "predictions" / "bin000003.png")).shape == (50, 70)
    assert (out2 / "predictions" / "overlay.mp4").is_file()

    # The library streams the same way; single-image predict is refused with a pointer to stream().
    model = load_model(run_dir / "model.onnx")
    stream = model.stream()
    results = [stream.apply(f) for _, f in read_frames(frames_dir)]
    assert np.array_equal(results[-1]["mask"], mask)
    with pytest.raises(Exception, match="stream"):
        model.predict([np.zeros((48, 64, 3), np.uint8)])


def test_predict_errors(trained, tmp_path):
    root, run_dir = trained
    mixed = tmp_path / "mixed"
    mixed.mkdir()
    Image.new("RGB", (32, 24)).save(mixed / "a1.png")
    Image.new("RGB", (30, 24)).save(mixed / "a2.png")
    args = ("predict.py", f"ckpt_path={run_dir}/model.onnx", f"hydra.run.dir={tmp_path}/p")
    proc = run_entry(*args, f"input={mixed}", root=root, check=False)
    assert proc.returncode == 2 and "a2.png" in proc.stderr
    bad = tmp_path / "broken.mp4"
    bad.write_bytes(b"not a video at all" * 20)
    proc = run_entry(*args, f"input={bad}", root=root, check=False)
    assert proc.returncode == 2 and "broken.mp4" in proc.stderr
