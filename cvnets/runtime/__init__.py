"""Deployment runtime for exported cvnets models: numpy, onnxruntime and Pillow only, never torch.

model = load_model("model.onnx")
for path in expand_inputs("photos/"):
    print(path, model.summarize(model.predict(read_image(path))[0]))
"""

from cvnets.runtime.decoders import DECODERS, Decoder
from cvnets.runtime.images import ImageLike, expand_inputs, read_image
from cvnets.runtime.metadata import ModelInfo
from cvnets.runtime.model import OnnxModel, load_model

__all__ = [
    "DECODERS",
    "Decoder",
    "ImageLike",
    "ModelInfo",
    "OnnxModel",
    "expand_inputs",
    "load_model",
    "read_image",
]
