# @package _global_
# Paper IV.B settings for the contact U-Net: full widths (64..512), 240x320 frames, BCE + Dice,
# Adam 1e-3 with cosine decay, batch 8, 100 epochs (the paper gives no optimiser details; these are ours).
# python -m training.train_tactile experiment=tactile_paper data.root=/path/to/tactile trainer=gpu
task_name: tactile_paper
input_size: [240, 320]
model:
  width_mult: 1.0
loss:
  name: bce_dice
optim:
  name: adam
  lr: 1.0e-3
  scheduler: cosine
data:
  batch_size: 8
trainer:
  max_epochs: 100
