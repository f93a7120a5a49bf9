# Paired visual crops + GelSight frames. layout: generated (make dataset + make tactile-dataset) or
# folders (real rig: <material>/<fragment>/visual/*.png and <material>/<fragment>/tactile/*.png).
_target_: training.datamodules.material.MaterialDataModule
_convert_: all
root: data/transfrag_default
layout: auto
tactile_root: null            # generated layout: default <root>/tactile; fragments without frames stay visual-only
variant: ${model.variant}
visual_size: ${visual_size}
tactile_size: ${tactile_size}
crop_margin: 0.1              # square crop around the instance mask, enlarged by this fraction per side
mask_background: false        # true: black out pixels outside the fragment's mask
min_pixels: 64                # fragments with fewer visible pixels give no visual sample
batch_size: 16
num_workers: 2
split: [0.7, 0.15, 0.15]      # train/val/test fractions of fragments, stratified by material
split_seed: ${seed}
split_file: null              # or JSON {"train": [fragment_ids], "val": [...], "test": [...]}
group_by: fragment            # or object: all fragments of one intact object in one split (stricter)
tactile_keep_fraction: null   # e.g. 0.33: keep frames for a seeded third of fragments (paper ~300 vs ~100)
max_tactile_frames: null      # cap of frames per fragment
tactile_dropout: 0.15         # fused training: chance to hide an available frame (trains the fallback path)
cache_visual: 4096            # crops (and as many tactile frames) kept in memory per worker
pin_memory: false
augment:                      # paper IV.C
  visual: {hflip: 0.5, rotation_deg: 15.0, brightness: 0.3, contrast: 0.3, saturation: 0.2, hue: 0.1,
           translate: [0.1, 0.1], scale: [0.9, 1.1], shear_deg: 5.0}
  tactile: {hflip: 0.5, rotation_deg: 10.0, brightness: 0.2, contrast: 0.2}
