model_checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: "epoch{epoch:03d}-iou{val/iou:.4f}"
  auto_insert_metric_name: false
  monitor: val/iou
  mode: max
  save_top_k: 1
  save_last: true     # last.ckpt is what ckpt_path=last resumes from
learning_rate_monitor:
  _target_: lightning.pytorch.callbacks.LearningRateMonitor
  logging_interval: epoch
wall_clock:           # time/wall_min beside each validation metric (learning curves against the clock)
  _target_: training.wall_clock.WallClock
resume_checkpoint:    # the latest full state after every epoch, apart from best/last: what a killed run resumes from
  _target_: training.resume_checkpoint.ResumeCheckpoint
  path: ${paths.output_dir}/resume/resume.ckpt
