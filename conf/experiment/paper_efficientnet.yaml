# @package _global_
# Table I baseline: the paper settings with a timm efficientnet encoder and a plain decoder.
defaults:
  - paper
  - override /model: efficientnet
task_name: paper_efficientnet
