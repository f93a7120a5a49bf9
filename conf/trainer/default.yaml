_target_: lightning.pytorch.Trainer
default_root_dir: ${paths.output_dir}
accelerator: auto
devices: 1
max_epochs: 100
precision: 32-true
log_every_n_steps: 10
check_val_every_n_epoch: 1
deterministic: false
benchmark: false
fast_dev_run: false   # true (or N batches) for a wiring check
