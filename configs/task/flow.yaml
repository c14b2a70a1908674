# @package _global_
# Optical flow: procedural layered pairs with exact flow, PWC-Net-lite (or model=flownet_s), EPE metrics.
# Classical methods: eval.py task=flow method=dis_fast|dis_medium|farneback (no checkpoint).
defaults:
  - override /data: flow_pairs
  - override /model: pwc_lite

task_name: flow
headline: epe   # mean end-point error in pixels over valid pixels, per pair then averaged; lower is better
headline_mode: min
folder:  # what data=folder reads for this task: FlyingChairs, Middlebury, Sintel or KITTI 2015 layouts
  dataset: cvnets.data.flow.FlowFolderDataset
  image_size: [256, 320]  # training crops when fine-tuning; evaluation reads each pair at its own size
  channels: 3

trainer:
  max_epochs: 1              # one pass over data.train.size procedural pairs (new pairs beat repeats)
  val_check_interval: 0.25   # validate (and keep the best checkpoint) four times during the pass
  precision: bf16-mixed      # bf16 autocast where there are bf16 kernels (README: Precision); export stays fp32
  gradient_clip_val: 1.0

module:
  _target_: cvnets.tasks.flow.FlowTask
  compile: false  # true: torch.compile the training/eval steps (Lightning's from_compiled); export stays eager
  loss: epe                  # multi-scale EPE on flow / 20; robust: (|du| + |dv| + 0.01)^0.4 for fine-tuning
  loss_weights: [0.005, 0.01, 0.02, 0.08, 0.32]  # finest to coarsest prediction (the papers' weights)
  # Pairs larger than the training frames: read first at the training area, then again at the scale that
  # puts their 95th-percentile motion at this fraction of the training width (never above full size);
  # eval.py and the runtime alike (cvnets.runtime.flow.rescaled_flow). 0: always at full size.
  rescale_motion: 0.1
  # Parameter-free coarse-to-fine Lucas-Kanade steps on the frames after the network, in eval and in the
  # exported graph (cvnets.models.flow.Refinement; docs/BENCHMARKS.md, optical flow). null: off.
  refine:
    scales: [4, 2, 1]  # frame averaged over s x s blocks, coarse to fine
    iters: 2           # Gauss-Newton steps per scale
    radius: 2          # the normal equations' window: a 5x5 box ...
    passes: 3          # ... applied three times (near a Gaussian; one box's steps drift, README)
    interpolation: bicubic  # frame 2 warped bicubically (bilinear pulls the steps towards whole pixels)
    highpass: 3        # frames minus their 7x7 mean: brightness changes are not motion
    robust: 0.03       # Lorentzian scale of the residual (occlusions weigh little)
    damping: 1.0e-7    # added to the normal equations' diagonal (1e-4 ignored faint texture: README)
    smooth_starts: [8, 16]  # also refine the flow's 8x8 and 16x16 block means
    global_start: 2.0  # and its mean over the frame, that start's residual counted double (0: off)
    blend: 0.05        # per pixel the starts weighted exp(-(r - r_min) / (blend r_min)), r their residuals
    fill: 1.0e-4       # untextured pixels take their surroundings' flow (push-pull, texture weights; 0: off)
  channels_last: true
  optimizer:
    _target_: torch.optim.AdamW
    lr: 0.001
    weight_decay: 0.0001
  scheduler:
    _target_: torch.optim.lr_scheduler.OneCycleLR
    max_lr: ${module.optimizer.lr}
    pct_start: 0.1
    interval: step
