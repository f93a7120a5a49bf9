# @package _global_
# Paper IV.C network trained from scratch on small (CPU-sized) data: what benchmarks/bench_material.py runs.
#   python -m training.train_material experiment=material_scratch data.root=... [model.variant=...]
# Two deviations from the paper, both options of the default config, measured in docs/training.md:
# * lr 1e-3 for the randomly initialised parts (tactile CNN, head; the visual ResNet too when no ImageNet
#   weights are given): at the paper's 1e-4 (a fine-tuning lr) the tactile-only model reached 0.45 train
#   accuracy on 20 frames after 120 steps, at 1e-3 0.95;
# * per-frame standardisation of the tactile input (model.tactile_norm=frame).
defaults:
  - material_paper
task_name: material_scratch_${model.variant}
model:
  tactile_norm: frame
optim:
  lr: 1.0e-4
  lr_scale: {visual: 10.0, tactile: 10.0, head: 10.0}
