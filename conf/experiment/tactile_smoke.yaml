# @package _global_
# A tiny CPU run of the contact U-Net (minutes): quarter widths (16..128), 120x160 input, few epochs.
defaults:
  - tactile_paper
  - override /trainer: cpu
task_name: tactile_smoke
input_size: [120, 160]
model:
  width_mult: 0.25
data:
  batch_size: 4
  num_workers: 0
trainer:
  max_epochs: 3
  log_every_n_steps: 1
logger:
  tensorboard: null
