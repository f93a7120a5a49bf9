# Where a training run writes (trainer, checkpoints, loggers, run_meta.json): Hydra's output dir of the job,
# i.e. the run folder or, in a multirun, the job's own sweep subfolder. Shared by conf/train*.yaml.
output_dir: ${hydra:runtime.output_dir}
