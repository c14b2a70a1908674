"""Decoding classification outputs (`probabilities`, (N, C)) into one result dict per image."""

from collections.abc import Mapping
from typing import Any

import numpy as np

from cvnets.errors import CvnetsError
from cvnets.runtime.metadata import ModelInfo

OUTPUTS = ("probabilities",)


def decode(outputs: Mapping[str, np.ndarray], info: ModelInfo) -> list[dict[str, Any]]:
    """Top class, its name and probability, and every class's probability, per image."""
    probabilities = outputs["probabilities"]
    if probabilities.ndim != 2 or probabilities.shape[1] != len(info.class_names):
        raise CvnetsError(
            f"{info.path}: output 'probabilities' has shape {probabilities.shape}, "
            f"but the metadata names {len(info.class_names)} classes"
        )
    results = []
    for row in probabilities:
        index = int(np.argmax(row))
        results.append(
            {
                "class_index": index,
                "class_name": info.class_names[index],
                "probability": float(row[index]),
                "probabilities": [float(p) for p in row],
            }
        )
    return results


def summarize(result: Mapping[str, Any]) -> str:
    """`<class_name>\\t<probability>`: the part of the CLI's per-image line after the file name."""
    return f"{result['class_name']}\t{result['probability']:.4f}"
