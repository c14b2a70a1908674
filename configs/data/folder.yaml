# Your images on disk, in the layout of the task's field (the task config's `folder.dataset` reads it):
#   classification: root/<class name>/*.png|jpg (any size, gray or RGB)
#   segmentation:   root/images/<stem>.png|jpg + root/masks/<stem>.png (+ root/classes.txt)
# With root/{train,val,test}/ each split reads its own folder; otherwise a stable hash of each path
# splits it 80/10/10, and eval.py reads it whole.
_target_: cvnets.data.DataModule
root: ???
image_size: ${folder.image_size}
channels: ${folder.channels}
reader_options: ${oc.select:folder.options,null}  # further arguments of the task's reader, if it has any
batch_size: 32
num_workers: auto  # loader processes; auto: none on <= 2 cores, else cores - 2 (max 8)
mean: [0.5]
std: [0.25]
train:
  _target_: ${folder.dataset}
  root: ${data.root}
  split: train
  image_size: ${data.image_size}
  channels: ${data.channels}
val:
  _target_: ${folder.dataset}
  root: ${data.root}
  split: val
  image_size: ${data.image_size}
  channels: ${data.channels}
test:
  _target_: ${folder.dataset}
  root: ${data.root}
  split: ${oc.select:eval_split,test}
  image_size: ${data.image_size}
  channels: ${data.channels}
