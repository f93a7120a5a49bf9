# @package _global_
# Paper experiment 1 settings for TransFragNet: Tversky (0.7/0.3), Adam lr 1e-4, batch 16,
# 100 epochs, 224x224, geometric + photometric augmentation (data group defaults).
# python -m training.train experiment=paper data.root=/path/to/dataset
task_name: paper_transfragnet
img_size: 224
loss:
  name: tversky
  tversky:
    alpha: 0.7
    beta: 0.3
optim:
  name: adam
  lr: 1.0e-4
data:
  batch_size: 16
trainer:
  max_epochs: 100
