# Our generator's layout (make dataset): images/, masks/, meta/ under root.
_target_: training.datamodules.datamodule.SegmentationDataModule
_convert_: all
root: data/transfrag
layout: ours
img_size: ${img_size}
batch_size: 16
num_workers: 4
split: [0.8, 0.1, 0.1]   # train/val/test fractions of a seeded permutation of the stems
split_seed: ${seed}
split_file: null          # or a JSON {"train": [stems], "val": [...], "test": [...]}
val_root: null            # or a separate validation directory (then all of root is training data)
pin_memory: false
augment:
  rotation_deg: 15.0
  crop_scale: [0.6, 1.0]
  hflip: 0.5
  vflip: 0.5
  brightness: 0.3
  contrast: 0.3
  hue: 0.05
  blur_p: 0.3
  blur_sigma: [0.1, 1.5]
