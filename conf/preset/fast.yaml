# @package _global_
# Quick look: lower resolution and samples. About 4x faster per image than the default.
resolution: [320, 240]
render:
  samples: 8
  adaptive_threshold: 0.1
brightness:
  target_mean: null
