# Procedural shape scenes with one box per visible object (from the occlusion-aware rendered masks):
# objects from ~8 px to half the image, clutter, partial occlusion, objects cut by the border, and
# empty images (min_objects 0). Generated on the fly, item i fixed by (seed, split, i).
_target_: cvnets.data.DataModule
image_size: 128
batch_size: 16  # twice the steps of 32 for 20% more time per scene, and more mAP per second
num_workers: auto
mean: [0.5, 0.5, 0.5]
std: [0.25, 0.25, 0.25]
scene:  # cvnets.data.synthetic.scenes.SceneConfig
  min_objects: 0
  max_objects: 8
  min_scale: 0.07    # circumscribed diameter as a fraction of min(H, W): ~9 px at 128
  max_scale: 0.5
  max_overlap: 0.5
  texture_strength: 1.0
  clutter: 0.5
  lighting: 0.3
  noise: 0.02
train:
  _target_: cvnets.data.detection.ShapeBoxesDataset
  split: train
  size: 12000
  seed: ${seed}
  image_size: ${data.image_size}
  scene: ${data.scene}
val:
  _target_: cvnets.data.detection.ShapeBoxesDataset
  split: val
  size: 200
  seed: ${seed}
  image_size: ${data.image_size}
  scene: ${data.scene}
test:
  _target_: cvnets.data.detection.ShapeBoxesDataset
  split: test
  size: 500
  seed: ${seed}
  image_size: ${data.image_size}
  scene: ${data.scene}
