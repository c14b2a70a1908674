# Procedural handwriting-like digits, generated on the fly: sample i of a split is fixed by (seed, split, i).
_target_: cvnets.data.DataModule
image_size: 28
batch_size: 128
num_workers: auto  # loader processes; auto: none on <= 2 cores, else cores - 2 (max 8)
mean: [0.1]
std: [0.25]
train:
  _target_: cvnets.data.classification.DigitsDataset
  split: train
  size: 60000
  seed: ${seed}
  image_size: ${data.image_size}
val:
  _target_: cvnets.data.classification.DigitsDataset
  split: val
  size: 5000
  seed: ${seed}
  image_size: ${data.image_size}
test:
  _target_: cvnets.data.classification.DigitsDataset
  split: test
  size: 10000
  seed: ${seed}
  image_size: ${data.image_size}
