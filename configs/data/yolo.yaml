# Photos with boxes in YOLO layout: images/ + labels/<stem>.txt (class cx cy w h, normalized); names in data.yaml or classes.txt
# With root/train/, val/, test/ each split reads its own folder (a missing test/ reads val/); otherwise one
# folder is split 80/10/10 by a stable hash of the file names. Any size, aspect, gray or RGB: letterboxed.
_target_: cvnets.data.DataModule
root: ???
layout: yolo
image_size: auto  # from the training boxes: 256, or up to 640 where they are small (README: Your photos)
channels: 3
augment: true  # box-aware flips, scale/translation and colour jitter on the training split
repeat: 27     # passes over the training photos per epoch (each augmented afresh): ~80 in all, counted at 256 px
mosaic: 0.0    # share of training samples tiled from four photos (YOLOv4's mosaic), then augmented
batch_size: 16
num_workers: auto
mean: [0.5]  # one value serves every channel (data.channels=1 for gray)
std: [0.25]
train:
  _target_: cvnets.data.detection.DetectionFolderDataset
  root: ${data.root}
  split: train
  layout: ${data.layout}
  image_size: ${data.image_size}
  channels: ${data.channels}
  augment: ${data.augment}
  repeat: ${data.repeat}
  mosaic: ${data.mosaic}
val:
  _target_: cvnets.data.detection.DetectionFolderDataset
  root: ${data.root}
  split: val
  layout: ${data.layout}
  image_size: ${data.image_size}
  channels: ${data.channels}
test:
  _target_: cvnets.data.detection.DetectionFolderDataset
  root: ${data.root}
  split: ${oc.select:eval_split,test}
  layout: ${data.layout}
  image_size: ${data.image_size}
  channels: ${data.channels}
