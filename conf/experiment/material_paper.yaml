# @package _global_
# Paper IV.C settings: 224x224 crops, 128x128 GelSight frames, Adam 1e-4 / wd 1e-4, plateau halving.
# python -m training.train_material experiment=material_paper data.root=/path/to/dataset [model.weights=resnet18.pth]
# The paper's imbalance (about 300 visual vs 100 tactile samples): data.tactile_keep_fraction=0.33
task_name: material_${model.variant}
visual_size: 224
tactile_size: 128
data:
  batch_size: 16
trainer:
  max_epochs: 100
