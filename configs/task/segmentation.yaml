# @package _global_
# Semantic segmentation: procedural shape scenes, U-Net, mIoU pooled over the split.
defaults:
  - override /data: scenes
  - override /model: unet

task_name: segmentation
headline: miou   # logged as val/miou and test/miou; selects the best checkpoint
headline_mode: max
folder:  # what data=folder reads for this task
  dataset: cvnets.data.segmentation.SegmentationFolderDataset
  image_size: 128
  channels: 3

trainer:
  max_epochs: 4
  precision: bf16-mixed  # ~2.5x faster on a CPU with AMX; fallbacks: README, Precision

module:
  _target_: cvnets.tasks.segmentation.SegmentationTask
  compile: false  # true: torch.compile the training/eval steps (Lightning's from_compiled); export stays eager
  dice_weight: 0.0  # > 0 adds a soft Dice term (helps rare classes; costs ~30% more per step on CPU)
  channels_last: true  # NHWC: faster convolutions on CPU (and most GPUs)
  optimizer:
    _target_: torch.optim.AdamW
    lr: 0.003
    weight_decay: 0.0001
  scheduler:
    _target_: torch.optim.lr_scheduler.OneCycleLR
    max_lr: ${module.optimizer.lr}
    pct_start: 0.1
    interval: step
