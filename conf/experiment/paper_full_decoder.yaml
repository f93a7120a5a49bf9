# @package _global_
# The paper settings with TransFragNet's first, literal decoder (deformable conv after each x2 step,
# 64/32 channels, torchvision's deform_conv2d): the side-by-side reference for the lean default decoder.
defaults:
  - paper
  - override /model: transfragnet_full
task_name: paper_transfragnet_full
