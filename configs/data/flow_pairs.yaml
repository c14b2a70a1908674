# FlyingChairs-style procedural pairs (cvnets.data.synthetic.flow): textured layers, each with its own
# affine motion, exact flow and occlusion. Pair i of a split is fixed by (seed, split, i).
_target_: cvnets.data.DataModule
# (H, W). Large enough that the motions (up to 15% of the width, a tail to 30%: 34 / 67 px) cover real
# ones: trained at 96x128 (motions <= 19 px) the model failed on a real pair with 30-60 px motions, at
# this size it beats Farneback there (docs/BENCHMARKS.md, optical flow).
image_size: [160, 224]
batch_size: 8
num_workers: auto      # loader processes; auto: none on <= 2 cores, else cores - 2 (max 8)
mean: [0.45, 0.45, 0.45]
std: [0.25, 0.25, 0.25]
flow:  # cvnets.data.synthetic.flow.FlowConfig
  min_objects: 2
  max_objects: 6
  min_scale: 0.15       # object extent, fraction of min(H, W)
  max_scale: 0.6
  max_motion: 0.15      # largest translation, fraction of the width
  large_motion: 0.1     # share of layers moving up to 2 x max_motion
  background_motion: 0.5
  max_rotation: 10.0    # degrees
  max_zoom: 0.1
  max_shear: 0.05
  thin: 0.3             # chance of a thin bar among the objects
  brightness: 0.08      # frame-2 lighting change
  contrast: 0.1
  blur: 0.2
  noise: 0.01
  texture_strength: 1.0
train:
  _target_: cvnets.data.flow.ProceduralFlowDataset
  split: train
  size: 24000  # pairs: 12000 at 96x128, 6000 at 128x176, 6000 at image_size (16 minutes on 2 AMD EPYC cores)
  progressive: [[12000, [96, 128]], [6000, [128, 176]]]  # coarse to fine: the first pairs rendered smaller,
               # trained on first (a 96x128 pair costs a third of a 160x224 one; docs/BENCHMARKS.md)
  seed: ${seed}
  image_size: ${data.image_size}
  flow: ${data.flow}
val:
  _target_: cvnets.data.flow.ProceduralFlowDataset
  split: val
  size: 100
  seed: ${seed}
  image_size: ${data.image_size}
  flow: ${data.flow}
test:
  _target_: cvnets.data.flow.ProceduralFlowDataset
  split: test
  size: 200
  seed: ${seed}
  image_size: ${data.image_size}
  flow: ${data.flow}
