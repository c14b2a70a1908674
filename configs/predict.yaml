# Predict with an exported ONNX model (torch-free, via cvnets.runtime):
#   python predict.py ckpt_path=model.onnx input=PATH [batch_size=64]
# input is an image file, a folder (every file directly inside it) or a quoted glob, e.g. "input='imgs/*.png'".
defaults:
  - _self_
  - paths: default
  - hydra: default

task_name: predict
ckpt_path: ???  # a .onnx file written by training or export
input: ???
batch_size: 64
annotations: null  # detection: a COCO file whose image and category ids predictions.json uses
output_file: ${paths.output_dir}/predictions.json
pictures_dir: ${paths.output_dir}/predictions  # <stem>_<name>.png for tasks that draw results (segmentation)
