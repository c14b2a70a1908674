"""Deployment runtime for exported cvnets models: numpy, onnxruntime and Pillow only, never torch.

model = load_model("model.onnx")
for path in expand_inputs("photos/"):
    image = read_image(path)
    result = model.predict(image)[0]
    print(path, model.summarize(result))
    for name, picture in model.render(result, image).items():  # e.g. a segmentation's overlay
        picture.save(f"{path.stem}_{name}.png")
"""

from cvnets.runtime.decoders import DECODERS, Decoder
from cvnets.runtime.images import ImageLike, expand_inputs, read_image
from cvnets.runtime.metadata import ModelInfo
from cvnets.runtime.model import OnnxModel, load_model
from cvnets.runtime.segmentation import overlay

__all__ = [
    "DECODERS",
    "Decoder",
    "ImageLike",
    "ModelInfo",
    "OnnxModel",
    "expand_inputs",
    "load_model",
    "overlay",
    "read_image",
]
