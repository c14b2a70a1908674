"""An exported .onnx file as an nn.Module, so eval.py scores it with the very metric code of a .ckpt."""

import json
from pathlib import Path
from typing import Any

import numpy as np
import onnx
import onnxruntime as ort
import torch
from torch import nn

from cvnets.errors import ConfigError


class OnnxNet(nn.Module):
    """Runs ONNX Runtime on CPU in `forward`; returns the graph's first output (the task's raw prediction)."""

    def __init__(self, path: str | Path, expected_task: str) -> None:
        super().__init__()
        path = Path(path)
        try:
            meta = {p.key: p.value for p in onnx.load(str(path), load_external_data=False).metadata_props}
        except Exception as e:
            raise ConfigError(f"ckpt_path {str(path)!r} is not a readable ONNX file ({e})") from e
        self.metadata = meta
        task = meta.get("cvnets.task")
        if task != expected_task:
            raise ConfigError(f"{path} is a model for task {task!r}, not {expected_task!r} (set task={task})")
        self.hparams: dict[str, Any] = {
            "class_names": json.loads(meta["cvnets.class_names"]),
            "image_size": json.loads(meta["cvnets.input_size"]),
            "in_channels": int(meta["cvnets.input_channels"]),
        }
        # everything else the model's metadata says (e.g. a digit model's framing), as text
        self.metadata_hparams = {k[len("cvnets.") :]: v for k, v in meta.items() if k.startswith("cvnets.")}
        self.session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        self.input_names = [node.name for node in self.session.get_inputs()]
        self.output = self.session.get_outputs()[0].name

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        """The graph's inputs positionally, in the graph's own order (as the task's network takes them)."""
        if len(inputs) != len(self.input_names):
            raise ValueError(
                f"this ONNX graph takes {len(self.input_names)} inputs {self.input_names}, got {len(inputs)}"
            )
        feed = {
            name: np.ascontiguousarray(x.detach().cpu().numpy(), dtype=np.float32)
            for name, x in zip(self.input_names, inputs, strict=True)
        }
        (y,) = self.session.run([self.output], feed)
        return torch.from_numpy(y).to(inputs[0].device)
