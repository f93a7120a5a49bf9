# @package _global_
# The authors' released network (Swin + plain FPN decoder) trained with BCE: the reference to beat.
defaults:
  - paper
  - override /model: reference_fpn
task_name: paper_reference
loss:
  name: bce
