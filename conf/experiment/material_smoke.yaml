# @package _global_
# A tiny CPU run to check the wiring end to end (seconds): small crops, two epochs, no export.
defaults:
  - material_paper
  - override /trainer: cpu
task_name: material_smoke
visual_size: 64
tactile_size: 32
export:
  after_fit: false
data:
  batch_size: 4
  num_workers: 0
trainer:
  max_epochs: 2
  log_every_n_steps: 1
