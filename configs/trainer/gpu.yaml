# @package _global_
# One or more GPUs (trainer.devices=N; with trainer=ddp semantics when N > 1: add trainer.strategy=...).
# bf16 autocast where the GPU has it; on older GPUs (no bf16) cvnets falls back to 16-mixed with a loss
# scaler, also when a task config asks for bf16 (cvnets.pipeline.build_trainer).
defaults:
  - default@trainer

trainer:
  accelerator: gpu
  devices: 1
  precision: bf16-mixed
  deterministic: false
  benchmark: true  # cuDNN picks the fastest convolution algorithms for the (fixed) input sizes

module:
  channels_last: true  # NHWC: tensor cores run convolutions without layout transposes

data:
  pin_memory: true     # page-locked batches copy to the GPU asynchronously
  num_workers: auto    # loader processes: cores - 2, up to 8
