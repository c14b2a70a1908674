# @package _global_
# Background subtraction: procedural CDnet-style videos, a scene-independent U-Net on the frame and two
# background estimates (BSUV-Net style), CDnet 2014 metrics. Classical methods: eval.py method=NAME.
defaults:
  - override /data: videos
  - override /model: bgs_unet

task_name: bgs
headline: f_measure   # CDnet's overall F (per video -> per category -> mean); selects the best checkpoint
headline_mode: max

trainer:
  max_epochs: 1           # one pass over data.train.size procedural clips (more scenes beat repeating fewer)
  val_check_interval: 0.25  # validate (and keep the best checkpoint) four times during the pass
  precision: bf16-mixed  # bf16 autocast where there are bf16 kernels (README: Precision); export stays fp32

module:
  _target_: cvnets.tasks.bgs.BackgroundSubtractionTask
  compile: false  # true: torch.compile the training/eval steps (Lightning's from_compiled); export stays eager
  threshold: 0.5       # foreground where the probability is at least this
  jaccard_weight: 1.0  # relaxed Jaccard term beside the BCE (Tezcan et al.)
  difference_channels: true  # add max |frame - background| channels (the classical cue) to the 9 inputs
  distortion_channels: true  # add |frame - a * background| channels, a the best brightness ratio (shadows)
  envelope_radius: 3         # add a channel: the frame's excess over the backgrounds' 7x7 range (jitter); 0: off
  signed_difference_channels: true  # add frame - empty background per colour (weak, coherent objects)
  pos_weight: 1.0      # BCE weight of motion pixels (> 1 trades precision for recall)
  channels_last: true
  optimizer:
    _target_: torch.optim.AdamW
    lr: 0.006
    weight_decay: 0.0001
  scheduler:
    _target_: torch.optim.lr_scheduler.OneCycleLR
    max_lr: ${module.optimizer.lr}
    pct_start: 0.1
    interval: step
