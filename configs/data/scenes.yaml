# Procedural shape scenes (background + circle, triangle, rectangle, star, cross), generated on the fly.
_target_: cvnets.data.DataModule
image_size: 128
batch_size: 16
num_workers: auto  # loader processes; auto: none on <= 2 cores, else cores - 2 (max 8)
mean: [0.5, 0.5, 0.5]
std: [0.25, 0.25, 0.25]
scene:  # difficulty knobs (cvnets.data.synthetic.scenes.SceneConfig)
  min_objects: 1
  max_objects: 5
  min_scale: 0.2     # object extent as a fraction of min(H, W)
  max_scale: 0.5
  max_overlap: 0.5   # how deeply objects may overlap (0 = never)
  texture_strength: 1.0
  clutter: 0.5
  lighting: 0.3
  noise: 0.02
train:
  _target_: cvnets.data.segmentation.ShapeScenesDataset
  split: train
  size: 8000
  seed: ${seed}
  image_size: ${data.image_size}
  scene: ${data.scene}
val:
  _target_: cvnets.data.segmentation.ShapeScenesDataset
  split: val
  size: 200
  seed: ${seed}
  image_size: ${data.image_size}
  scene: ${data.scene}
test:
  _target_: cvnets.data.segmentation.ShapeScenesDataset
  split: test
  size: 500
  seed: ${seed}
  image_size: ${data.image_size}
  scene: ${data.scene}
