"""What the runtime does per task: a new task adds a module and one DECODERS line, shared code stays as is."""

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from cvnets.runtime import bgs, classification, detection, flow, segmentation
from cvnets.runtime.metadata import ModelInfo


@dataclass(frozen=True)
class Decoder:
    """A task's side of inference: image -> graph input, outputs -> results, a result -> text and pictures.

    Results are JSON data, plus numpy arrays (e.g. a class map) only where `render` draws them as pictures.
    """

    outputs: tuple[str, ...]  # the graph outputs `decode` reads; checked when a model loads
    # One image -> float32 (channels, H, W) in [0, 1]; images whose arrays have equal shapes share a batch.
    # None for tasks that take frame sequences (they have `stream` instead).
    prepare: Callable[[Image.Image, ModelInfo], np.ndarray] | None
    # A batch's outputs and its images' own (H, W) sizes -> one result dict per image.
    decode: (
        Callable[[Mapping[str, np.ndarray], ModelInfo, Sequence[tuple[int, int]]], list[dict[str, Any]]]
        | None
    )
    summarize: Callable[[Mapping[str, Any]], str]  # a result -> one line of text
    check: Callable[[ModelInfo], None] | None = None  # raises CvnetsError at load for metadata the task lacks
    # A result and its input image -> pictures worth saving beside it, by name; None: results are all JSON.
    render: Callable[[Mapping[str, Any], Image.Image, ModelInfo], dict[str, Image.Image]] | None = None
    # The graph's input names, each float32 (N, channels, H, W) in [0, 1]; checked when a model loads.
    # `prepare` and `predict` serve single-input tasks; others feed `OnnxModel.run` a mapping by name.
    inputs: tuple[str, ...] = ("image",)
    # Tasks whose input is a frame sequence (a video): the model -> a stateful object whose
    # `apply(frame)` returns a result per frame in order (None while it has none yet: flow's first
    # frame), and `reset()` starts another sequence.
    stream: Callable[[Any], Any] | None = None
    # Fields with their own results format (detection: COCO results): predict.py's records, an optional
    # annotation file's content and the model's ModelInfo -> what predictions.json holds.
    results: Callable[[list[dict[str, Any]], Any, ModelInfo], Any] | None = None
    # A stream result's own data files (flow: `.flo`) beside its pictures: (result, folder, result number
    # from 1) -> the paths written, by kind.
    write: Callable[[Mapping[str, Any], Path, int], dict[str, str]] | None = None
    # What one result of a stream is, for rates ("frames/s", "pairs/s").
    unit: str = "frames"


DECODERS: dict[str, Decoder] = {
    "classification": Decoder(
        classification.OUTPUTS, classification.prepare, classification.decode, classification.summarize
    ),
    "segmentation": Decoder(
        segmentation.OUTPUTS,
        segmentation.prepare,
        segmentation.decode,
        segmentation.summarize,
        check=segmentation.check,
        render=segmentation.render,
    ),
    "detection": Decoder(
        detection.OUTPUTS,
        detection.prepare,
        detection.decode,
        detection.summarize,
        check=detection.check,
        render=detection.render,
        results=lambda records, annotations, info: detection.coco_results(
            records, annotations, info.class_names
        ),
    ),
    "bgs": Decoder(
        bgs.OUTPUTS,
        None,
        None,
        bgs.summarize,
        check=bgs.check,
        render=bgs.render,
        inputs=bgs.INPUTS,
        stream=bgs.stream,
    ),
    "flow": Decoder(
        flow.OUTPUTS,
        None,
        None,
        flow.summarize,
        check=flow.check,
        render=flow.render,
        inputs=flow.INPUTS,
        stream=flow.stream,
        write=flow.write,
        unit="pairs",
    ),
}
