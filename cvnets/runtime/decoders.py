"""Which decoder turns a task's raw outputs into results: a new task adds a module and one DECODERS line."""

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from cvnets.runtime import classification
from cvnets.runtime.metadata import ModelInfo


@dataclass(frozen=True)
class Decoder:
    """A task's output decoding: batch outputs -> one result dict per image, and a one-line result summary."""

    outputs: tuple[str, ...]  # the graph outputs `decode` reads; checked when a model loads
    decode: Callable[[Mapping[str, np.ndarray], ModelInfo], list[dict[str, Any]]]
    summarize: Callable[[Mapping[str, Any]], str]


DECODERS: dict[str, Decoder] = {
    "classification": Decoder(classification.OUTPUTS, classification.decode, classification.summarize),
}
