# Procedural fixed-camera videos with CDnet 2014 ground truth (cvnets.data.synthetic.videos), one challenge
# category per clip in turn; clip i of a split is fixed by (seed, split, i), and splits have different scenes.
_target_: cvnets.data.DataModule
image_size: 128
batch_size: 8        # clips per training batch; each gives data.samples_per_clip frames (96 frames)
num_workers: auto    # loader processes; auto: cores - 2 (max 8), at least min_workers
min_workers: 2       # rendering a clip costs more than training on it: 2 workers and 1 torch thread
                     # trained 27% faster on 2 cores than rendering in the training process
mean: [0.45, 0.45, 0.45]
std: [0.25, 0.25, 0.25]
samples_per_clip: 12 # training frames drawn from each clip's temporal ROI (they share its rendering, which
                     # costs more than training on them: 12 took 6% more time than 8 for 50% more frames)
video:  # cvnets.data.synthetic.videos.VideoConfig
  frames: 48         # per clip
  warmup: 16         # frames before the temporal ROI: the background model's start-up
  min_objects: 1
  max_objects: 4
  min_scale: 0.08    # object extent as a fraction of min(H, W)
  max_scale: 0.45
  min_speed: 0.004   # fraction of min(H, W) per frame
  max_speed: 0.03
  walkers: 0.4       # share of the moving objects that are pedestrians (upright, legs parting as they walk)
  sun: 0.35          # share of the day clips where the sun goes in or out over part of the scene
  trees: 0.3         # share of dynamicBackground's moving regions that are trees (branches over the sky)
  categories: [baseline, dynamicBackground, cameraJitter, shadow, intermittentObjectMotion, badWeather,
               lowFramerate, nightVideos, thermal, turbulence]
train:
  _target_: cvnets.data.bgs.ProceduralVideosDataset
  split: train
  size: 10000        # clips (9-11 minutes on 2 AMD EPYC cores in bf16, the <= 15 minute bar)
  progressive: [[6000, 64], [2000, 96]]  # coarse to fine: the first 6000 clips at 64x64, the next 2000 at
                     # 96x96, the last 2000 at image_size; a 64x64 clip costs ~a third of a 128x128 one, and
                     # the fully convolutional network learns the same cues from it (docs/BENCHMARKS.md)
  seed: ${seed}
  image_size: ${data.image_size}
  samples_per_clip: ${data.samples_per_clip}
  video: ${data.video}
val:
  _target_: cvnets.data.bgs.ProceduralVideosDataset
  split: val
  size: 30           # clips, every frame in order: 3 per category (10 picked mid-run checkpoints on noise)
  seed: ${seed}
  image_size: ${data.image_size}
  video: ${data.video}
test:
  _target_: cvnets.data.bgs.ProceduralVideosDataset
  split: test
  size: 100          # clips, 10 per category: with 3, one clip decided a category (a tiny figure at night:
                     # F 0); two models read 0.834 / 0.837 on 30 clips and 0.857 / 0.852 on these 100
  seed: ${seed}
  image_size: ${data.image_size}
  video: ${data.video}
