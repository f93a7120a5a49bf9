# @package _global_
# The authors' settings: 640x480 at 256 samples (slow on CPU: ~100 s per image on 2 cores).
resolution: [640, 480]
render:
  samples: 256
  adaptive_threshold: 0.01
  denoiser: NONE
num_images: 27000
