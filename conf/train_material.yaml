# Material classifier (paper IV.C): python -m training.train_material [experiment=...] [key=value ...]
# Same layout as conf/train.yaml; the trainer/, callbacks/ and logger/ groups are shared with segmentation.
#   ablation side by side:  python -m training.train_material -m model.variant=visual,tactile,fused
defaults:
  - data: material_pairs
  - model: material_fusion
  - trainer: default
  - callbacks: default
  - logger: many
  - paths: default              # paths.output_dir (conf/paths/)
  - hydra: default              # run/sweep folders (conf/hydra/); the sweep subdir is overridden below
  - _self_                    # below the shared groups so the checkpoint monitor below wins
  - experiment: material_paper

task_name: train_material
seed: 1234                    # seeds torch/numpy/python and dataloader workers; stored in run_meta.json
visual_size: 224              # paper: RGB crops 3x224x224
tactile_size: 128             # paper: GelSight frames 3x128x128
optimized_metric: val/acc_best
ckpt_path: null               # a checkpoint to resume from, or "last"
test_after_fit: true
label_smoothing: 0.0          # paper: plain cross-entropy
job_devices: null             # parallel multirun: job n sees GPU job_devices[n % len]
export:                       # ONNX + safetensors + metadata of the best checkpoint under <run>/export
  after_fit: true
  exporter: dynamo            # or legacy (TorchScript: same graph here, exports ~5x faster)
  opset: 18

optim:                        # paper: Adam lr 1e-4, weight decay 1e-4, ReduceLROnPlateau halving the lr
  name: adam
  lr: 1.0e-4
  weight_decay: 1.0e-4
  lr_scale: {visual: 1.0, tactile: 1.0, head: 1.0}   # per-part lr = lr * scale (paper: one lr); see material_scratch
  scheduler: plateau
  plateau:
    monitor: val/loss
    factor: 0.5
    patience: 10              # the paper gives none; 5 halved the lr every 6 epochs on a noisy small val set
    min_lr_fraction: 0.0625   # floor per group = initial lr / 16 (at most four halvings); null = no floor

callbacks:
  model_checkpoint:
    filename: "epoch{epoch:03d}-acc{val/acc:.4f}"
    monitor: val/acc
    mode: max

hydra:
  sweep:
    subdir: ${hydra.job.num}_${model.variant}   # the ablation's jobs are named by their variant
