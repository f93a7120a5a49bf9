# Contact-segmentation U-Net (paper IV.B, fig. 10): python -m training.train_tactile [experiment=...] [k=v]
# Reuses the trainer/, callbacks/ and logger/ groups of conf/train.yaml; make train-tactile runs it.
defaults:
  - _self_
  - data: tactile
  - model: tactile_unet
  - trainer: default
  - callbacks: default
  - logger: many
  - paths: default               # paths.output_dir (conf/paths/)
  - hydra: default               # run/sweep folders (conf/hydra/)
  - experiment: tactile_paper   # paper-ish settings; tactile_smoke = a tiny CPU run
  - hparams_search: null

task_name: train_tactile
seed: 1234               # seeds torch/numpy/python and dataloader workers; stored in every output's metadata
input_size: [240, 320]   # network input (H, W); GelSight Mini frames are 240x320 (a multiple of 16: no padding)
use_difference: true     # input = frame + (frame - background): a real sensor always gives both
threshold: 0.5
optimized_metric: val/iou_best
ckpt_path: null          # a checkpoint to resume from, or "last" (with hydra.run.dir of the old run)
test_after_fit: true     # IoU on the held-out fragments, overall and per material
export_after_fit: true   # ONNX + safetensors + metadata of the best checkpoint, parity-checked
job_devices: null

loss:                    # the paper: binary cross-entropy + Dice
  name: bce_dice
  bce_dice:
    bce_weight: 1.0
    dice_weight: 1.0
    smooth: 1.0

optim:
  name: adam
  lr: 1.0e-3
  weight_decay: 0.0
  scheduler: cosine

export:
  opset: 19
  parity:
    batch: 2
    seed: 0
    atol: 1.0e-3
    max_mask_disagreement: 0.001
