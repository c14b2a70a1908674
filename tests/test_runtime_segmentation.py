"""cvnets.runtime and predict.py on a tiny fully-convolutional segmenter exported here."""

import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import onnx
import pytest
import torch
from PIL import Image
from test_runtime import random_image, run_predict, torchless_environment
from torch import nn

from cvnets.errors import CvnetsError
from cvnets.runtime import load_model, overlay
from cvnets.runtime.metadata import parse_metadata

CLASS_NAMES = ["background", "circle", "star", "square"]
PALETTE = [[0, 0, 0], [230, 25, 75], [60, 180, 75], [0, 130, 200]]
SIZE_MULTIPLE = 4  # two stride-2 stages, and a skip connection that needs the sizes to line up
ODD_SIZE = (150, 201)  # (H, W), neither a multiple of SIZE_MULTIPLE
METADATA = {
    "cvnets.task": "segmentation",
    "cvnets.class_names": json.dumps(CLASS_NAMES),
    "cvnets.input_size": "[64, 64]",
    "cvnets.input_channels": "3",
    "cvnets.version": "0.1.0",
    "cvnets.size_multiple": str(SIZE_MULTIPLE),
    "cvnets.palette": json.dumps(PALETTE),
}


class TinySegmenter(nn.Module):
    """Normalizes inside the graph, goes 4x down and back up; returns (logits, class_map) at input size."""

    def __init__(self) -> None:
        super().__init__()
        self.register_buffer("mean", torch.full((1, 3, 1, 1), 0.5))
        self.register_buffer("std", torch.full((1, 3, 1, 1), 0.25))
        self.stem = nn.Conv2d(3, 8, 3, padding=1)
        self.down = nn.Sequential(
            nn.Conv2d(8, 8, 3, stride=2, padding=1), nn.ReLU(), nn.Conv2d(8, 8, 3, stride=2, padding=1)
        )
        self.head = nn.Conv2d(16, len(CLASS_NAMES), 3, padding=1)

    def forward(self, image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        skip = torch.relu(self.stem((image - self.mean) / self.std))
        coarse = nn.functional.interpolate(torch.relu(self.down(skip)), scale_factor=4, mode="nearest")
        logits = self.head(torch.cat([skip, coarse], dim=1))
        return logits, logits.argmax(dim=1)


@dataclass
class Exported:
    path: Path
    module: TinySegmenter


def with_metadata(source: Path, target: Path, metadata: dict[str, str]) -> Path:
    """A copy of the ONNX file `source` at `target` whose metadata_props are exactly `metadata`."""
    model = onnx.load(str(source))
    del model.metadata_props[:]
    for key, value in metadata.items():
        model.metadata_props.add(key=key, value=value)
    onnx.save(model, str(target))
    return target


@pytest.fixture(scope="module")
def segmenter(tmp_path_factory: pytest.TempPathFactory) -> Exported:
    torch.manual_seed(0)
    module = TinySegmenter().eval()
    path = tmp_path_factory.mktemp("models") / "segmenter.onnx"
    torch.onnx.export(
        module,
        (torch.rand(2, 3, 32, 48),),
        str(path),
        dynamo=False,
        opset_version=17,
        input_names=["image"],
        output_names=["logits", "class_map"],
        dynamic_axes={
            "image": {0: "batch", 2: "height", 3: "width"},
            "logits": {0: "batch", 2: "height", 3: "width"},
            "class_map": {0: "batch", 1: "height", 2: "width"},
        },
    )
    return Exported(with_metadata(path, path, METADATA), module)


@pytest.fixture(scope="module")
def torchless_env(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    return torchless_environment(tmp_path_factory.mktemp("block_torch"))


def assert_matches_torch(class_map: np.ndarray, module: TinySegmenter, padded: np.ndarray) -> None:
    """`class_map` is torch's argmax on the same padded input, cropped to the class map's size.

    Pixels whose top two logits are within 1e-4 may go either way, as float rounding differs.
    """
    with torch.no_grad():
        logits = module(torch.from_numpy(padded))[0][0].numpy()
    height, width = class_map.shape
    logits = logits[:, :height, :width]
    top_two = np.sort(logits, axis=0)[-2:]
    clear = top_two[1] - top_two[0] > 1e-4
    assert clear.mean() > 0.99
    np.testing.assert_array_equal(class_map[clear], logits.argmax(axis=0)[clear])


def test_metadata_palette_and_size_multiple() -> None:
    info = parse_metadata(Path("m.onnx"), METADATA)
    assert info.size_multiple == SIZE_MULTIPLE
    assert info.palette == tuple(tuple(color) for color in PALETTE)
    bad_values = [
        ("size_multiple", "0"),
        ("size_multiple", "2.5"),
        ("size_multiple", "four"),
        ("palette", "[[0, 0]]"),
        ("palette", "[[0, 0, 256]]"),
        ("palette", '{"background": [0, 0, 0]}'),
    ]
    for key, value in bad_values:
        with pytest.raises(CvnetsError, match=rf"m\.onnx.*cvnets\.{key}"):
            parse_metadata(Path("m.onnx"), {**METADATA, f"cvnets.{key}": value})


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"cvnets.size_multiple": None}, r"needs metadata 'cvnets\.size_multiple'"),
        ({"cvnets.palette": None}, r"needs metadata 'cvnets\.palette'"),
        ({"cvnets.palette": json.dumps(PALETTE[:3])}, r"'cvnets\.palette' has 3 colors.*4 classes"),
    ],
)
def test_load_rejects_segmentation_metadata_it_cannot_use(
    segmenter: Exported, tmp_path: Path, change: dict[str, str | None], message: str
) -> None:
    metadata = {key: value for key, value in {**METADATA, **change}.items() if value is not None}
    path = with_metadata(segmenter.path, tmp_path / "bad.onnx", metadata)
    with pytest.raises(CvnetsError, match=rf"bad\.onnx: .*{message}"):
        load_model(path)


def test_padding_replicates_edges_and_the_graph_needs_it(segmenter: Exported) -> None:
    model = load_model(segmenter.path)
    image = random_image(ODD_SIZE[::-1], "RGB", seed=1)
    batch = model.preprocess(image)
    height, width = ODD_SIZE
    assert batch.shape == (1, 3, 152, 204)
    np.testing.assert_allclose(batch[0, :, :height, :width], np.asarray(image).transpose(2, 0, 1) / 255.0)
    np.testing.assert_array_equal(batch[0, :, height:, :], np.repeat(batch[0, :, height - 1 : height], 2, 1))
    np.testing.assert_array_equal(batch[0, :, :, width:], np.repeat(batch[0, :, :, width - 1 : width], 3, 2))
    with pytest.raises(Exception, match=r"(?i)concat|dimension|shape"):
        model.run(np.zeros((1, 3, height, width), dtype=np.float32))


@pytest.mark.parametrize("mode", ["RGB", "L", "RGBA"])
def test_odd_size_class_map_matches_torch(segmenter: Exported, mode: str) -> None:
    model = load_model(segmenter.path)
    image = random_image(ODD_SIZE[::-1], mode, seed=2)
    result = model.predict(image)[0]
    class_map = result["class_map"]
    assert class_map.shape == ODD_SIZE and class_map.dtype == np.uint8
    assert_matches_torch(class_map, segmenter.module, model.preprocess(image))
    counts = np.bincount(class_map.ravel(), minlength=len(CLASS_NAMES))
    assert result["class_pixels"] == {CLASS_NAMES[i]: int(n) for i, n in enumerate(counts) if n}
    assert sum(result["class_pixels"].values()) == class_map.size
    assert model.summarize(result) == " ".join(f"{k}={v}" for k, v in result["class_pixels"].items())


def test_images_of_different_sizes_in_one_call(segmenter: Exported) -> None:
    model = load_model(segmenter.path)
    sizes = [ODD_SIZE, (64, 64), (149, 203), (33, 17), ODD_SIZE]  # (149, 203) pads like ODD_SIZE
    images = [random_image((w, h), "RGB", seed=10 + i) for i, (h, w) in enumerate(sizes)]
    results = model.predict(images, batch_size=3)
    assert [r["class_map"].shape for r in results] == sizes
    for image, result in zip(images, results, strict=True):
        assert_matches_torch(result["class_map"], segmenter.module, model.preprocess(image))
        assert sum(result["class_pixels"].values()) == image.width * image.height
    with pytest.raises(ValueError, match="different shapes"):
        model.preprocess(images[:2])


def test_overlay_tints_classes_and_keeps_background(segmenter: Exported) -> None:
    image = Image.new("RGB", (5, 4), (100, 100, 100))
    class_map = np.zeros((4, 5), dtype=np.uint8)
    class_map[1:3, 2:] = 2
    blended = np.asarray(overlay(image, class_map, PALETTE, alpha=0.5))
    np.testing.assert_array_equal(blended[class_map == 0], 100)
    np.testing.assert_array_equal(blended[class_map == 2], np.tile([80, 140, 88], (6, 1)))

    model = load_model(segmenter.path)
    photo = random_image((21, 13), "L", seed=3)
    result = model.predict(photo)[0]
    pictures = model.render(result, photo)
    assert set(pictures) == {"classes", "overlay"}
    assert pictures["classes"].mode == "L" and pictures["classes"].size == photo.size
    np.testing.assert_array_equal(np.asarray(pictures["classes"]), result["class_map"])
    assert pictures["overlay"].mode == "RGB" and pictures["overlay"].size == photo.size


def test_predict_cli_writes_class_maps_and_overlays(
    segmenter: Exported, torchless_env: dict[str, str], tmp_path: Path
) -> None:
    folder = tmp_path / "inputs"
    folder.mkdir()
    random_image((53, 37), "L", seed=1).save(folder / "a.jpg")
    random_image(ODD_SIZE[::-1], "RGBA", seed=2).save(folder / "a.png")  # same stem as a.jpg
    (folder / "c.png").write_bytes(b"\x89PNG\r\n\x1a\n truncated")
    run_dir = tmp_path / "run"

    done = run_predict(torchless_env, run_dir, f"ckpt_path={segmenter.path}", f"input={folder}")

    assert done.returncode == 1, done.stderr
    assert "c.png" in done.stderr and "Traceback" not in done.stderr
    lines = [line.split("\t") for line in done.stdout.splitlines() if "\t" in line]
    assert [Path(file).name for file, _ in lines] == ["a.jpg", "a.png"]
    assert all(re.fullmatch(r"(\w+=\d+)( \w+=\d+)*", summary) for _, summary in lines)

    report = json.loads((run_dir / "predictions.json").read_text())
    assert [Path(e["file"]).name for e in report["errors"]] == ["c.png"]
    model = load_model(segmenter.path)
    written = set()
    for record in report["predictions"]:
        assert set(record) == {"file", "class_pixels", "files"}
        with Image.open(record["file"]) as source:
            size = source.size
        with Image.open(record["files"]["classes"]) as classes:
            assert classes.mode == "L" and classes.size == size
            class_map = np.asarray(classes)
        assert class_map.max() < len(CLASS_NAMES)
        np.testing.assert_array_equal(class_map, model.predict(record["file"])[0]["class_map"])
        assert sum(record["class_pixels"].values()) == size[0] * size[1]
        with Image.open(record["files"]["overlay"]) as picture:
            assert picture.size == size
        written.update(record["files"].values())
    assert {Path(p).parent for p in written} == {run_dir / "predictions"}
    assert len(written) == 4  # a.jpg's and a.png's pictures do not overwrite each other
