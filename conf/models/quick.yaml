# make models ARGS="--preset quick": the whole chain in a few minutes on 2 CPU cores (python -m training.models_chain).
# A wiring check: a handful of tiny fast-preset renders, a few optimiser steps per network. Every card and
# metric carries `note`: these are NOT usable models.
# Each list is passed to its command as Hydra overrides; the chain itself sets the paths (output_dir,
# dataset_dir, data.root, data.tactile_root), `seed` and the test/export switches, so those keys are refused here.
name: quick
note: "quick preset: not a usable model"
seed: 0

dataset:                      # python -m datagen.generate (skipped when --dataset DIR is given)
  generate: [preset=fast, num_images=8, "resolution=[160,120]", render.samples=4, "fragments.per_image=[2,5]"]

tactile:                      # python -m datagen.tactile_dataset: the GelSight frames of the dataset's fragments
  args: [contacts_per_edge=1, max_frames_per_fragment=2, material_model=true]   # 320x240 frames, as the rig's sensor

segmenter:                    # python -m training.train (TransFragNet)
  experiment: smoke           # a 1-block Swin at 64x64
  args: [logger=csv, trainer.max_epochs=2, data.num_workers=0, optim.lr=1.0e-3, +trainer.enable_progress_bar=false]
  checkpoint: last            # the final weights (val IoU on one image is noise), tested and exported
  export: {exporter: dynamo, opset: 19}

contact_unet:                 # python -m training.train_tactile (contact U-Net on the tactile frames)
  experiment: tactile_smoke
  args: [logger=csv, trainer.max_epochs=1, "input_size=[48,64]", model.width_mult=0.0625, data.batch_size=8,
         +trainer.enable_progress_bar=false]
  checkpoint: last
  export: {exporter: legacy, opset: 19}

material:                     # python -m training.train_material (visual-tactile fused classifier)
  experiment: material_smoke
  args: [logger=csv, trainer.max_epochs=1, visual_size=32, tactile_size=32, +trainer.enable_progress_bar=false]
  checkpoint: last
  export: {exporter: legacy, opset: 18}
