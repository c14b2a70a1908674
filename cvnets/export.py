"""ONNX export with metadata and a self-check against PyTorch in ONNX Runtime; fails loudly on mismatch."""

import os
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import torch

from cvnets.errors import CvnetsError
from cvnets.tasks.base import ExportSpec

OPSET = 17  # >= 16 for grid_sample, which the flow models need
ATOL = 1e-4


def export_onnx(spec: ExportSpec, path: str | Path) -> dict[str, float]:
    """Write `spec.module` to `path` (atomically) after checking it on every example batch.

    Returns the largest absolute difference per output between ONNX Runtime and PyTorch.
    """
    if len(spec.examples) < 2 or len({len(x) for x in spec.examples}) < 2:
        raise ValueError("export needs example batches of at least two batch sizes (1 and > 1)")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    module = spec.module.eval().cpu()
    try:
        with torch.no_grad():
            torch.onnx.export(
                module,
                (spec.examples[0],),
                str(tmp),
                dynamo=False,
                input_names=["image"],
                output_names=spec.output_names,
                dynamic_axes=spec.dynamic_axes,
                opset_version=OPSET,
            )
        model = onnx.load(str(tmp))
        for key, value in spec.metadata.items():
            model.metadata_props.add(key=key, value=value)
        onnx.checker.check_model(model)
        onnx.save(model, str(tmp))
        diffs = check_against_torch(spec, tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return diffs


def check_against_torch(spec: ExportSpec, onnx_path: Path) -> dict[str, float]:
    """Run each example through PyTorch and ONNX Runtime; outputs must agree within ATOL."""
    session = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    worst = dict.fromkeys(spec.output_names, 0.0)
    for x in spec.examples:
        with torch.no_grad():
            ref = [t.numpy() for t in spec.module(x)]
        got = session.run(spec.output_names, {"image": x.numpy()})
        for name, r, g in zip(spec.output_names, ref, got, strict=True):
            if r.shape != g.shape:
                raise CvnetsError(f"ONNX export check failed: {name} has shape {g.shape}, PyTorch {r.shape}")
            diff = float(np.abs(r.astype(np.float64) - g).max()) if r.size else 0.0
            worst[name] = max(worst[name], diff)
            if diff > ATOL and np.issubdtype(r.dtype, np.floating):
                raise CvnetsError(
                    f"ONNX export check failed: {name} differs from PyTorch by {diff:.2e} "
                    f"(> {ATOL}) at batch {len(x)}, input {tuple(x.shape)}"
                )
        spec.check(ref, got)
    return worst
