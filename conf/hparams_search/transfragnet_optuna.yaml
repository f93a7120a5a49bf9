# @package _global_
# Optuna search over TransFragNet: python -m training.train -m hparams_search=transfragnet_optuna
# Each trial is a Hydra job with its own output dir (hydra.sweep.subdir) and one device
# (trainer.devices=1; with a parallel launcher set job_devices=[0,1,...] to pin one GPU per job).
defaults:
  - override /hydra/sweeper: optuna

optimized_metric: val/iou_best

trainer:
  devices: 1

hydra:
  mode: MULTIRUN
  sweeper:
    _target_: hydra_plugins.hydra_optuna_sweeper.optuna_sweeper.OptunaSweeper
    storage: null            # or sqlite:///sweep.db (needs sqlalchemy<2 with optuna<3)
    study_name: transfragnet
    n_jobs: 1
    direction: maximize
    n_trials: 20
    sampler:
      _target_: optuna.samplers.TPESampler
      seed: 1234
      n_startup_trials: 8
    params:
      optim.lr: tag(log, interval(1e-5, 1e-3))
      optim.weight_decay: choice(0.0, 1e-5, 1e-4)
      data.batch_size: choice(8, 16)
      loss.tversky.alpha: interval(0.5, 0.9)
      model.fpn_dim: choice(96, 128, 192)
