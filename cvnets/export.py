"""ONNX export with metadata and a self-check against PyTorch in ONNX Runtime; fails loudly on mismatch."""

import os
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import torch

from cvnets.errors import CvnetsError
from cvnets.tasks.base import ExampleInput, ExportSpec

OPSET = 17  # >= 16 for grid_sample, which the flow models need
ATOL = 1e-4


def export_onnx(spec: ExportSpec, path: str | Path) -> dict[str, float]:
    """Write `spec.module` to `path` (atomically) after checking it on every example batch.

    The graph gets one input per `spec.input_names`, fed by each example's tensors in that order.
    Returns the largest absolute difference per output between ONNX Runtime and PyTorch.
    """
    examples = [example_inputs(spec, x) for x in spec.examples]
    if len(examples) < 2 or len({len(x[0]) for x in examples}) < 2:
        raise ValueError("export needs example batches of at least two batch sizes (1 and > 1)")
    unknown = sorted(set(spec.dynamic_axes) - set(spec.input_names) - set(spec.output_names))
    if unknown:
        raise ValueError(f"dynamic_axes names {unknown}, which are neither inputs nor outputs of the graph")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    module = spec.module.eval().cpu()
    try:
        with torch.no_grad():
            torch.onnx.export(
                module,
                examples[0],
                str(tmp),
                dynamo=False,
                input_names=list(spec.input_names),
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


def example_inputs(spec: ExportSpec, example: ExampleInput) -> tuple[torch.Tensor, ...]:
    """One example as the tuple of tensors the graph's inputs take, in `spec.input_names` order."""
    inputs = tuple(example) if isinstance(example, list | tuple) else (example,)
    if len(inputs) != len(spec.input_names) or not all(isinstance(x, torch.Tensor) for x in inputs):
        raise ValueError(
            f"each export example must give {len(spec.input_names)} tensor(s), one per input "
            f"{spec.input_names}; got {_describe_values(inputs)}"
        )
    return inputs


def check_against_torch(spec: ExportSpec, onnx_path: Path) -> dict[str, float]:
    """Run each example through PyTorch and ONNX Runtime; outputs must agree within ATOL.

    The graph must take exactly `spec.input_names`, in that order (the exporter drops unused inputs).
    """
    session = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    found = [node.name for node in session.get_inputs()]
    if found != list(spec.input_names):
        raise CvnetsError(
            f"ONNX export check failed: the graph's inputs are {found}, expected {list(spec.input_names)} "
            "(an input the module does not use is dropped from the graph)"
        )
    worst = dict.fromkeys(spec.output_names, 0.0)
    reference = (spec.module if spec.reference is None else spec.reference).eval().cpu()
    for example in spec.examples:
        inputs = example_inputs(spec, example)
        where = f"at batch {len(inputs[0])}, {_describe_inputs(spec.input_names, inputs)}"
        with torch.no_grad():
            ref = [t.numpy() for t in reference(*inputs)]
        feed = {
            name: np.ascontiguousarray(x.numpy()) for name, x in zip(spec.input_names, inputs, strict=True)
        }
        got = session.run(spec.output_names, feed)
        for name, r, g in zip(spec.output_names, ref, got, strict=True):
            if r.shape != g.shape:
                raise CvnetsError(
                    f"ONNX export check failed: {name} has shape {g.shape}, PyTorch {r.shape} ({where})"
                )
            diff = float(np.abs(r.astype(np.float64) - g).max()) if r.size else 0.0
            worst[name] = max(worst[name], diff)
            if spec.elementwise and diff > ATOL and np.issubdtype(r.dtype, np.floating):
                raise CvnetsError(
                    f"ONNX export check failed: {name} differs from PyTorch by {diff:.2e} (> {ATOL}) {where}"
                )
        spec.check(ref, got)
    return worst


def _describe_inputs(names: list[str], inputs: tuple[torch.Tensor, ...]) -> str:
    """`input (1, 3, 8, 8)`, or `inputs image1 (1, 3, 8, 8), image2 (1, 3, 8, 8)`, for error messages."""
    if len(inputs) == 1:
        return f"input {tuple(inputs[0].shape)}"
    return "inputs " + ", ".join(f"{n} {tuple(x.shape)}" for n, x in zip(names, inputs, strict=True))


def _describe_values(values: tuple[object, ...]) -> str:
    parts = [str(tuple(v.shape)) if isinstance(v, torch.Tensor) else type(v).__name__ for v in values]
    return f"{len(values)}: {', '.join(parts)}"
