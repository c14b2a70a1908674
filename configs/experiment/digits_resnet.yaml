# @package _global_
# python train.py experiment=digits_resnet: a small ResNet with label smoothing on the digits.
defaults:
  - override /task: classification
  - override /model: resnet

trainer:
  max_epochs: 4
module:
  label_smoothing: 0.05
  optimizer:
    lr: 0.003
