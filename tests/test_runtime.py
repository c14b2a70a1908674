"""cvnets.runtime and predict.py against a tiny classifier exported here, also with torch unimportable."""

import json
import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import onnx
import pytest
import torch
from PIL import Image
from torch import nn

from cvnets.errors import CvnetsError, DataError
from cvnets.runtime import expand_inputs, load_model, read_image
from cvnets.runtime.metadata import parse_metadata

REPO_ROOT = Path(__file__).resolve().parents[1]
CLASS_NAMES = ["cat", "dog", "bird"]
INPUT_SIZE = (20, 24)  # (H, W), not square, so a swapped H and W shows
BLOCK_TORCH = '''
import sys


class _BlockTorch:
    """Makes `import torch` fail as if torch were not installed."""

    def find_spec(self, name, path=None, target=None):
        if name == "torch" or name.startswith("torch."):
            raise ModuleNotFoundError(f"No module named {name!r} (blocked by the test)", name=name)
        return None


sys.meta_path.insert(0, _BlockTorch())
'''


class TinyClassifier(nn.Module):
    """Normalization inside the graph, as the export contract asks; returns (logits, probabilities)."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.register_buffer("mean", torch.full((1, channels, 1, 1), 0.5))
        self.register_buffer("std", torch.full((1, channels, 1, 1), 0.25))
        self.conv = nn.Conv2d(channels, 8, 3, padding=1)
        self.head = nn.Linear(8, len(CLASS_NAMES))

    def forward(self, image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        features = torch.relu(self.conv((image - self.mean) / self.std)).amax(dim=(2, 3))
        logits = self.head(features)
        return logits, logits.softmax(dim=1)


@dataclass
class Exported:
    path: Path
    module: TinyClassifier


def export_classifier(path: Path, channels: int, metadata: dict[str, str] | None) -> Exported:
    torch.manual_seed(channels)
    module = TinyClassifier(channels).eval()
    torch.onnx.export(
        module,
        (torch.rand(2, channels, *INPUT_SIZE),),
        str(path),
        dynamo=False,
        input_names=["image"],
        output_names=["logits", "probabilities"],
        dynamic_axes={"image": {0: "batch"}, "logits": {0: "batch"}, "probabilities": {0: "batch"}},
        opset_version=17,
    )
    model = onnx.load(str(path))
    for key, value in (metadata or {}).items():
        model.metadata_props.add(key=key, value=value)
    onnx.save(model, str(path))
    return Exported(path, module)


def cvnets_metadata(channels: int) -> dict[str, str]:
    return {
        "cvnets.task": "classification",
        "cvnets.class_names": json.dumps(CLASS_NAMES),
        "cvnets.input_size": json.dumps(list(INPUT_SIZE)),
        "cvnets.input_channels": str(channels),
        "cvnets.version": "0.1.0",
    }


@pytest.fixture(scope="module")
def rgb(tmp_path_factory: pytest.TempPathFactory) -> Exported:
    return export_classifier(tmp_path_factory.mktemp("models") / "rgb.onnx", 3, cvnets_metadata(3))


@pytest.fixture(scope="module")
def gray(tmp_path_factory: pytest.TempPathFactory) -> Exported:
    return export_classifier(tmp_path_factory.mktemp("models") / "gray.onnx", 1, cvnets_metadata(1))


def torchless_environment(site_dir: Path) -> dict[str, str]:
    """Environment for subprocesses in which `import torch` fails (a sitecustomize in site_dir blocks it)."""
    (site_dir / "sitecustomize.py").write_text(BLOCK_TORCH)
    env = {key: value for key, value in os.environ.items() if key != "HYDRA_FULL_ERROR"}
    env["PYTHONPATH"] = os.pathsep.join([str(site_dir), str(REPO_ROOT)])
    return env


@pytest.fixture(scope="module")
def torchless_env(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    return torchless_environment(tmp_path_factory.mktemp("block_torch"))


def random_image(size: tuple[int, int], mode: str, seed: int) -> Image.Image:
    """A random RGB image of `size` (W, H), converted to `mode`."""
    pixels = np.random.default_rng(seed).integers(0, 256, (size[1], size[0], 3), dtype=np.uint8)
    return Image.fromarray(pixels).convert(mode)


def test_load_model_reads_metadata(rgb: Exported) -> None:
    info = load_model(rgb.path).info
    assert info.path == rgb.path
    assert info.task == "classification"
    assert info.class_names == tuple(CLASS_NAMES)
    assert info.input_size == INPUT_SIZE
    assert info.channels == 3
    assert info.version == "0.1.0"
    assert info.size_multiple is None and info.palette is None


def test_parse_metadata_optional_fields_and_bad_values() -> None:
    props = {
        **cvnets_metadata(1),
        "cvnets.size_multiple": "32",
        "cvnets.palette": "[[0, 0, 0], [255, 128, 0]]",
    }
    info = parse_metadata(Path("m.onnx"), props)
    assert info.channels == 1
    assert info.size_multiple == 32
    assert info.palette == ((0, 0, 0), (255, 128, 0))

    for key, value in [("input_size", "[0, 24]"), ("input_channels", "2"), ("class_names", "cat")]:
        with pytest.raises(CvnetsError, match=rf"m\.onnx.*cvnets\.{key}"):
            parse_metadata(Path("m.onnx"), {**props, f"cvnets.{key}": value})


def test_load_model_rejects_missing_and_foreign_files(tmp_path: Path) -> None:
    with pytest.raises(CvnetsError, match=r"missing\.onnx"):
        load_model(tmp_path / "missing.onnx")
    plain = export_classifier(tmp_path / "plain.onnx", 3, metadata=None).path
    with pytest.raises(CvnetsError, match=r"plain\.onnx.*not a cvnets model"):
        load_model(plain)
    garbage = tmp_path / "garbage.onnx"
    garbage.write_bytes(b"not a protobuf")
    with pytest.raises(CvnetsError, match=r"garbage\.onnx"):
        load_model(garbage)


def test_preprocess_takes_any_size_mode_and_kind(rgb: Exported, gray: Exported, tmp_path: Path) -> None:
    png = tmp_path / "photo.png"
    random_image((40, 30), "RGB", seed=1).save(png)
    sixteen_bit = Image.fromarray(np.random.default_rng(2).integers(0, 65536, (9, 9), dtype=np.uint16))
    images = [
        random_image((7, 13), "L", seed=3),
        random_image((31, 17), "RGB", seed=4),
        random_image((5, 9), "RGBA", seed=5),
        random_image((11, 3), "P", seed=6),
        sixteen_bit,
        np.random.default_rng(7).integers(0, 256, (15, 21, 3), dtype=np.uint8),
        np.random.default_rng(8).random((6, 10)),
        png,
        str(png),
    ]
    assert sixteen_bit.mode == "I;16"
    for exported, channels in [(rgb, 3), (gray, 1)]:
        batch = load_model(exported.path).preprocess(images)
        assert batch.shape == (len(images), channels, *INPUT_SIZE)
        assert batch.dtype == np.float32
        assert batch.min() >= 0.0 and batch.max() <= 1.0
        # 16-bit and float inputs are scaled to [0, 1], not clipped to white or black.
        assert 0.3 < batch[4].mean() < 0.7 and 0.3 < batch[6].mean() < 0.7


def test_preprocess_maps_colors_exactly(rgb: Exported, gray: Exported) -> None:
    color = Image.new("RGBA", (7, 5), (255, 0, 51, 10))  # alpha is dropped, like training's reader
    np.testing.assert_allclose(load_model(rgb.path).preprocess(color)[0, :, 0, 0], [1.0, 0.0, 0.2])
    white16 = Image.fromarray(np.full((3, 4), 65535, dtype=np.uint16))
    mid_gray = Image.new("L", (9, 2), 51)
    np.testing.assert_allclose(load_model(gray.path).preprocess([white16, mid_gray])[:, 0, 0, 0], [1.0, 0.2])


def test_predict_matches_torch(rgb: Exported) -> None:
    model = load_model(rgb.path)
    images = [random_image((33 + i, 17 + 2 * i), "RGB", seed=10 + i) for i in range(5)]
    batch = model.preprocess(images)
    with torch.no_grad():
        logits, probabilities = (t.numpy() for t in rgb.module(torch.from_numpy(batch)))

    raw = model.run(batch)
    assert set(raw) == {"logits", "probabilities"}
    np.testing.assert_allclose(raw["logits"], logits, atol=1e-5)

    results = model.predict(images, batch_size=2)  # 3 batches, the last one short
    assert len(results) == len(images)
    for result, expected in zip(results, probabilities, strict=True):
        index = int(expected.argmax())
        assert result["class_index"] == index
        assert result["class_name"] == CLASS_NAMES[index]
        assert result["probability"] == pytest.approx(float(expected[index]), abs=1e-5)
        np.testing.assert_allclose(result["probabilities"], expected, atol=1e-5)
    assert model.summarize(results[0]) == f"{results[0]['class_name']}\t{results[0]['probability']:.4f}"


def test_unreadable_files_are_data_errors_naming_the_file(rgb: Exported, tmp_path: Path) -> None:
    corrupt = tmp_path / "x.png"
    corrupt.write_bytes(np.random.default_rng(0).bytes(256))
    text = tmp_path / "notes.txt"
    text.write_text("not an image\n")
    truncated = tmp_path / "cut.png"
    random_image((64, 64), "RGB", seed=0).save(truncated)
    truncated.write_bytes(truncated.read_bytes()[:200])
    for path in [corrupt, text, truncated, tmp_path / "absent.png"]:
        with pytest.raises(DataError, match=re.escape(path.name)):
            read_image(path)
    with pytest.raises(DataError, match=r"x\.png"):
        load_model(rgb.path).predict([corrupt])


def test_expand_inputs(tmp_path: Path) -> None:
    folder = tmp_path / "imgs"
    (folder / "sub").mkdir(parents=True)
    for name in ["b.png", "a.png", "c.txt", ".hidden", "sub/d.png"]:
        (folder / name).write_bytes(b"")
    assert expand_inputs(folder / "b.png") == [folder / "b.png"]
    assert expand_inputs(str(folder)) == [folder / "a.png", folder / "b.png", folder / "c.txt"]
    assert expand_inputs(f"{folder}/*.png") == [folder / "a.png", folder / "b.png"]
    assert expand_inputs(f"{folder}/**/*.png") == [folder / "a.png", folder / "b.png", folder / "sub/d.png"]
    (tmp_path / "empty").mkdir()
    for spec in [f"{folder}/*.jpg", str(tmp_path / "absent"), str(tmp_path / "empty")]:
        with pytest.raises(CvnetsError, match=re.escape(spec)):
            expand_inputs(spec)


def test_runtime_works_without_torch(rgb: Exported, torchless_env: dict[str, str], tmp_path: Path) -> None:
    image = tmp_path / "img.png"
    random_image((30, 26), "RGB", seed=3).save(image)
    script = f"""
import json, sys
try:
    import torch
except ImportError:
    pass
else:
    sys.exit("torch was importable")
from cvnets.runtime import load_model
result = load_model({str(rgb.path)!r}).predict({str(image)!r})[0]
assert not any(m == "torch" or m.startswith("torch.") for m in sys.modules), "torch got imported"
print(json.dumps(result))
"""
    done = subprocess.run(
        [sys.executable, "-c", script], env=torchless_env, capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr
    result, expected = json.loads(done.stdout), load_model(rgb.path).predict(image)[0]
    assert result["class_index"] == expected["class_index"]
    assert result["probabilities"] == pytest.approx(expected["probabilities"], abs=1e-6)


def run_predict(env: dict[str, str], run_dir: Path, *overrides: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "predict.py", *overrides, f"hydra.run.dir={run_dir}"],
        cwd=REPO_ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )


def test_predict_cli_reports_bad_files_and_predicts_the_rest(
    rgb: Exported, torchless_env: dict[str, str], tmp_path: Path
) -> None:
    folder = tmp_path / "inputs"
    folder.mkdir()
    random_image((32, 32), "RGB", seed=1).save(folder / "a.png")
    random_image((17, 40), "L", seed=2).save(folder / "b.jpg")
    (folder / "c.png").write_text("not an image")
    run_dir = tmp_path / "run"

    done = run_predict(torchless_env, run_dir, f"ckpt_path={rgb.path}", f"input={folder}", "batch_size=2")

    assert done.returncode == 1, done.stderr
    assert "c.png" in done.stderr and "Traceback" not in done.stderr
    lines = [line.split("\t") for line in done.stdout.splitlines() if "\t" in line]
    assert [(Path(file).name, name in CLASS_NAMES) for file, name, _ in lines] == [
        ("a.png", True),
        ("b.jpg", True),
    ]
    assert str(run_dir / "predictions.json") in done.stdout
    report = json.loads((run_dir / "predictions.json").read_text())
    assert [Path(p["file"]).name for p in report["predictions"]] == ["a.png", "b.jpg"]
    keys = {"file", "class_index", "class_name", "probability", "probabilities"}
    assert set(report["predictions"][0]) == keys
    assert not (run_dir / "predictions").exists()  # classification draws no pictures
    assert [Path(e["file"]).name for e in report["errors"]] == ["c.png"]


@pytest.mark.parametrize(
    ("ckpt_name", "input_name", "message"),
    [
        ("missing.onnx", "inputs", "missing.onnx"),
        ("model.ckpt", "inputs", ".onnx file"),
        (None, "nothing/*.png", "nothing"),
    ],
)
def test_predict_cli_usage_errors_exit_2(
    rgb: Exported,
    torchless_env: dict[str, str],
    tmp_path: Path,
    ckpt_name: str | None,
    input_name: str,
    message: str,
) -> None:
    (tmp_path / "inputs").mkdir()
    random_image((8, 8), "RGB", seed=0).save(tmp_path / "inputs" / "a.png")
    ckpt = rgb.path if ckpt_name is None else tmp_path / ckpt_name
    done = run_predict(torchless_env, tmp_path / "run", f"ckpt_path={ckpt}", f"input={tmp_path / input_name}")
    assert done.returncode == 2
    assert done.stderr.startswith("error: ") and message in done.stderr
    assert "Traceback" not in done.stderr
