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
from cvnets.runtime.images import ImageLike, to_batch, to_pil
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
        self.session = session
        self.info = info
        self.decoder = decoder

    def __repr__(self) -> str:
        return f"OnnxModel({str(self.info.path)!r}, task={self.info.task!r})"

    def preprocess(self, images: ImageLike | Iterable[ImageLike]) -> np.ndarray:
        """Images of any size and mode -> float32 (N, channels, H, W) batch in [0, 1] at the input size."""
        pil_images = [to_pil(image) for image in _as_list(images)]
        return to_batch(pil_images, self.info.input_size, self.info.channels)

    def run(self, batch: np.ndarray) -> dict[str, np.ndarray]:
        """Run the graph on a preprocessed batch; raw outputs by name."""
        if batch.ndim != 4 or batch.shape[1] != self.info.channels:
            raise ValueError(f"expected a (N, {self.info.channels}, H, W) batch, got shape {batch.shape}")
        values = self.session.run(None, {INPUT_NAME: np.ascontiguousarray(batch, dtype=np.float32)})
        return dict(zip(self.output_names, values, strict=True))

    def predict(self, images: ImageLike | Iterable[ImageLike], batch_size: int = 64) -> list[dict[str, Any]]:
        """Decoded results, one per image in order, inferring `batch_size` images at a time."""
        if batch_size < 1:
            raise ValueError(f"batch_size must be at least 1, got {batch_size}")
        items = _as_list(images)
        results: list[dict[str, Any]] = []
        for start in range(0, len(items), batch_size):
            outputs = self.run(self.preprocess(items[start : start + batch_size]))
            results.extend(self.decoder.decode(outputs, self.info))
        return results

    def summarize(self, result: Mapping[str, Any]) -> str:
        """One line describing a `predict` result, e.g. `cat\\t0.9731` for classification."""
        return self.decoder.summarize(result)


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
