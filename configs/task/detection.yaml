# @package _global_
# Object detection: procedural shape scenes with boxes, a YOLO-style anchor-free detector, COCO mAP.
defaults:
  - override /data: shape_boxes
  - override /model: yolo

task_name: detection
headline: map   # COCO mAP@[.5:.95], logged as val/map and test/map; selects the best checkpoint
headline_mode: max
folder:  # what data=folder reads for this task (data=coco and data=yolo say the layout)
  dataset: cvnets.data.detection.DetectionFolderDataset
  image_size: 256
  channels: 3

trainer:
  max_epochs: 3  # 2,250 steps of 16 scenes (docs/BENCHMARKS.md: batch 16 at lr 0.005 learns most per second)
  precision: bf16-mixed  # bf16 autocast where there are bf16 kernels (README: Precision); export stays fp32
  gradient_clip_val: 10.0

module:
  _target_: cvnets.tasks.detection.DetectionTask
  compile: false  # true: torch.compile the training/eval steps (Lightning's from_compiled); export stays eager
  export_nms: true  # the graph ends in NMS: outputs detections + num_detections; false: raw boxes + scores
  nms:  # the exported graph's (and predict.py's) thresholds, as YOLOv8 predicts (conf 0.25, IoU 0.7)
    score_threshold: 0.25
    iou_threshold: 0.7
    max_detections: 100
  eval_nms:  # the metric's: COCO ranks detections, so keep nearly all (YOLOv8 validates at conf 0.001)
    score_threshold: 0.001
    iou_threshold: 0.7
    max_detections: 100
  channels_last: true
  optimizer:
    _target_: torch.optim.AdamW
    lr: 0.005
    weight_decay: 0.0005
  scheduler:
    _target_: torch.optim.lr_scheduler.OneCycleLR
    max_lr: ${module.optimizer.lr}
    pct_start: 0.1
    interval: step
