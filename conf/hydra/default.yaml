# Run and sweep folders of the training entry points (conf/train*.yaml), by task_name.
# chdir=false: relative paths in the config (data.root=...) stay relative to where the command ran.
run:
  dir: outputs/${task_name}/runs/${now:%Y-%m-%d_%H-%M-%S}
sweep:
  dir: multirun/${task_name}/${now:%Y-%m-%d_%H-%M-%S}
  subdir: ${hydra.job.num}   # each sweep job writes its own output dir
job:
  chdir: false
