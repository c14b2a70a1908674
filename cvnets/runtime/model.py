"""An exported cvnets ONNX model: metadata, preprocessing, raw inference and per-task decoding."""

import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import onnxruntime as ort
from PIL import Image

from cvnets import __version__
from cvnets.errors import CvnetsError
from cvnets.runtime.decoders import DECODERS
from cvnets.runtime.images import ImageLike, to_pil
from cvnets.runtime.metadata import ModelInfo, parse_metadata

INPUT_NAME = "image"


class OnnxModel:
    """A loaded model; `predict` goes from images to decoded results, `preprocess` and `run` are its steps."""

    def __init__(self, session: ort.InferenceSession, info: ModelInfo) -> None:
        """Check that the graph matches the export contract for `info.task`, so mismatches fail at load."""
        decoder = DECODERS.get(info.task)
        if decoder is None:
            raise CvnetsError(
                f"{info.path}: task {info.task!r} is not supported by this runtime (cvnets {__version__}); "
                f"supported tasks: {', '.join(sorted(DECODERS))}"
            )
        inputs = [node.name for node in session.get_inputs()]
        if inputs != [INPUT_NAME]:
            raise CvnetsError(f"{info.path}: expected one input named {INPUT_NAME!r}, found {inputs}")
        self.output_names = [node.name for node in session.get_outputs()]
        missing = [name for name in decoder.outputs if name not in self.output_names]
        if missing:
            raise CvnetsError(
                f"{info.path}: a {info.task} model needs outputs {missing}, found {self.output_names}"
            )
        if decoder.check is not None:
            decoder.check(info)
        self.session = session
        self.info = info
        self.decoder = decoder

    def __repr__(self) -> str:
        return f"OnnxModel({str(self.info.path)!r}, task={self.info.task!r})"

    def preprocess(self, images: ImageLike | Iterable[ImageLike]) -> np.ndarray:
        """Images of any size and mode -> the float32 (N, channels, H, W) batch in [0, 1] the graph takes.

        H and W are the task's choice (the input size for classification, each image's own size padded
        to the size multiple for segmentation); images that preprocess to different shapes are an error.
        """
        arrays = [self.decoder.prepare(to_pil(image), self.info) for image in _as_list(images)]
        if not arrays:
            return np.zeros((0, self.info.channels, *self.info.input_size), dtype=np.float32)
        shapes = sorted({array.shape for array in arrays})
        if len(shapes) > 1:
            raise ValueError(
                f"these images preprocess to different shapes {shapes}, so they cannot share a batch; "
                "preprocess them separately, or use predict, which groups them by shape"
            )
        return np.stack(arrays)

    def run(self, batch: np.ndarray) -> dict[str, np.ndarray]:
        """Run the graph on a preprocessed batch; raw outputs by name."""
        if batch.ndim != 4 or batch.shape[1] != self.info.channels:
            raise ValueError(f"expected a (N, {self.info.channels}, H, W) batch, got shape {batch.shape}")
        values = self.session.run(None, {INPUT_NAME: np.ascontiguousarray(batch, dtype=np.float32)})
        return dict(zip(self.output_names, values, strict=True))

    def predict(self, images: ImageLike | Iterable[ImageLike], batch_size: int = 64) -> list[dict[str, Any]]:
        """Decoded results, one per image in order, inferring at most `batch_size` images at a time.

        Images are taken `batch_size` at a time (so memory stays bounded) and those whose preprocessed
        arrays have the same shape run together.
        """
        if batch_size < 1:
            raise ValueError(f"batch_size must be at least 1, got {batch_size}")
        items = _as_list(images)
        results: dict[int, dict[str, Any]] = {}
        for start in range(0, len(items), batch_size):
            pil_images = [to_pil(image) for image in items[start : start + batch_size]]
            arrays = [self.decoder.prepare(image, self.info) for image in pil_images]
            by_shape: dict[tuple[int, ...], list[int]] = {}
            for index, array in enumerate(arrays):
                by_shape.setdefault(array.shape, []).append(index)
            for indices in by_shape.values():
                outputs = self.run(np.stack([arrays[i] for i in indices]))
                sizes = [(pil_images[i].height, pil_images[i].width) for i in indices]
                decoded = self.decoder.decode(outputs, self.info, sizes)
                results.update((start + i, result) for i, result in zip(indices, decoded, strict=True))
        return [results[index] for index in range(len(items))]

    def summarize(self, result: Mapping[str, Any]) -> str:
        """One line describing a `predict` result, e.g. `cat\\t0.9731` for classification."""
        return self.decoder.summarize(result)

    def render(self, result: Mapping[str, Any], image: ImageLike) -> dict[str, Image.Image]:
        """Pictures of a `predict` result and its input, by name (`classes`, `overlay` for segmentation).

        Empty for tasks whose results are all JSON, such as classification.
        """
        if self.decoder.render is None:
            return {}
        return self.decoder.render(result, to_pil(image), self.info)


def load_model(path: str | os.PathLike) -> OnnxModel:
    """Open a cvnets ONNX file on the CPU; a missing, unloadable or non-cvnets file is a CvnetsError."""
    path = Path(path)
    if not path.is_file():
        raise CvnetsError(f"model file {path} does not exist")
    options = ort.SessionOptions()
    options.log_severity_level = 3  # errors only: ORT's optimizer warnings are noise to a CLI user
    try:
        session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    except Exception as exc:  # ORT raises its own exception types for unparsable or invalid graphs.
        raise CvnetsError(f"{path}: not a loadable ONNX model ({exc})") from exc
    return OnnxModel(session, parse_metadata(path, session.get_modelmeta().custom_metadata_map))


def _as_list(images: ImageLike | Iterable[ImageLike]) -> list[ImageLike]:
    if isinstance(images, (Image.Image, np.ndarray, str, os.PathLike)):
        return [images]
    return list(images)
