# An ImageFolder on disk: root/<class name>/*.png|jpg (any size, gray or RGB), or root/{train,val,test}/<class>/.
# Without split subfolders a stable hash of each path splits it 80/10/10; eval.py reads it whole.
_target_: cvnets.data.DataModule
root: ???
image_size: 28
channels: 1
batch_size: 128
num_workers: auto  # loader processes; auto: none on <= 2 cores, else cores - 2 (max 8)
mean: [0.5]
std: [0.5]
train:
  _target_: cvnets.data.classification.ImageFolderDataset
  root: ${data.root}
  split: train
  image_size: ${data.image_size}
  channels: ${data.channels}
val:
  _target_: cvnets.data.classification.ImageFolderDataset
  root: ${data.root}
  split: val
  image_size: ${data.image_size}
  channels: ${data.channels}
test:
  _target_: cvnets.data.classification.ImageFolderDataset
  root: ${data.root}
  split: ${oc.select:eval_split,test}
  image_size: ${data.image_size}
  channels: ${data.channels}
