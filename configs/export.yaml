# python export.py task=<task> ckpt_path=FILE.ckpt [output=FILE.onnx]
defaults:
  - _self_
  - data: digits
  - model: lenet
  - trainer: default
  - paths: default
  - hydra: default
  - task: classification

seed: 42
ckpt_path: ???
# Default: next to the checkpoint, with the suffix .onnx.
output: null
hydra:
  output_subdir: null
  run:
    dir: ${paths.output_root}/${task_name}/export_${now:%Y-%m-%d}_${now:%H-%M-%S}
