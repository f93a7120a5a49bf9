# @package _global_
# A tiny CPU run to check the wiring end to end (seconds): a 1-block Swin at 64x64, two epochs.
defaults:
  - paper
  - override /trainer: cpu
task_name: smoke
img_size: 64
model:
  fpn_dim: 32
  decoder_dims: [16, 8]
  backbone_kwargs:
    embed_dim: 24
    depths: [1, 1, 1, 1]
    num_heads: [1, 1, 2, 2]
data:
  batch_size: 4
  num_workers: 0
trainer:
  max_epochs: 2
  log_every_n_steps: 1
