# @package _global_
# Digit classification: procedural handwriting-like digits, LeNet-5 style CNN, accuracy.
defaults:
  - override /data: digits
  - override /model: lenet

task_name: classification
headline: accuracy   # logged as val/accuracy and test/accuracy; selects the best checkpoint
headline_mode: max
folder:  # what data=folder reads for this task
  dataset: cvnets.data.classification.ImageFolderDataset
  image_size: 28
  channels: 1
  options:  # the reader's own arguments (data.reader_options); eval.py sets them to the scored model's
    framing: resize  # or digit: each image framed like MNIST at its own size, as predict.py does

module:
  _target_: cvnets.tasks.classification.ClassificationTask
  compile: false  # true: torch.compile the training/eval steps (Lightning's from_compiled); export stays eager
  label_smoothing: 0.1  # soft targets: real handwriting is read better (docs/BENCHMARKS.md, transfer)
  framing: ${oc.select:data.framing,${oc.select:data.reader_options.framing,resize}}  # how predict.py turns an image into the input: digit (MNIST framing) or resize
  optimizer:
    _target_: torch.optim.AdamW
    lr: 0.004
    weight_decay: 0.0001
  scheduler:
    _target_: torch.optim.lr_scheduler.OneCycleLR
    max_lr: ${module.optimizer.lr}
    pct_start: 0.15
    interval: step
