# Simulated GelSight Mini frames (make tactile-dataset) or real frames (frames/ + masks/ + background.png).
_target_: training.datamodules.tactile.TactileDataModule
_convert_: all
root: data/transfrag_default/tactile
layout: auto               # sim | folder | auto
input_size: ${input_size}
frame_size: [240, 320]     # the sensor's frame (H, W); other sizes are refused. null = accept any
use_difference: ${use_difference}
batch_size: 8
num_workers: 2
split: [0.8, 0.1, 0.1]     # train/val/test fractions of FRAGMENTS (never frames: presses of one edge look alike)
split_seed: ${seed}
split_file: null           # or a JSON {"train": [fragment ids], "val": [...], "test": [...]}
pin_memory: false
augment:                   # physics-preserving only: no hue, no blur, no scale
  rotation_deg: 5.0
  hflip: 0.5
  vflip: 0.5
  brightness: 0.15         # one factor on frame and background (LED/exposure change)
  contrast: 0.15
