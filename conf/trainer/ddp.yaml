# Lightning's own DDP (one process per GPU). Under SLURM, Lightning reads the SLURM_* variables itself:
# srun python -m training.train trainer=ddp trainer.devices=4 trainer.num_nodes=2
defaults:
  - default
accelerator: gpu
devices: 4
num_nodes: 1
strategy: ddp
sync_batchnorm: true
precision: 16-mixed
use_distributed_sampler: true
