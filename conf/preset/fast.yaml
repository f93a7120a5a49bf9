# @package _global_
# Quick look: lower resolution and samples. About 4x faster per image than the default.
# Brightness stays normalised (the default brightness.target_mean): the exposure is solved after the render
# from its linear pixels, so it costs nothing, and without it 45 % of fast renders had over a fifth of their
# pixels blown out to white (175 seed-100 scenes, Dec 2026) -- useless for training.
resolution: [320, 240]
render:
  samples: 8
  adaptive_threshold: 0.1
