# @package _global_
# Table I baseline: the paper settings with a timm mobilenet encoder and a plain decoder.
defaults:
  - paper
  - override /model: mobilenet
task_name: paper_mobilenet
