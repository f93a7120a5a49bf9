# Training entry point: python -m training.train [experiment=...] [group=option] [key=value]
# Structure follows the lightning-hydra-template: one group per concern, experiments override them.
defaults:
  - _self_
  - data: transfrag
  - model: transfragnet
  - trainer: default
  - callbacks: default
  - logger: many
  - paths: default               # paths.output_dir (conf/paths/)
  - hydra: default               # run/sweep folders (conf/hydra/)
  - experiment: paper  # paper settings (table I) are the default experiment
  - hparams_search: null

task_name: train
seed: 1234            # seeds torch/numpy/python and dataloader workers; stored in run_meta.json
img_size: 224         # Swin fixes its input size at construction, so model and data share this
threshold: 0.5
optimized_metric: val/iou_best   # returned to the Optuna sweeper
ckpt_path: null       # a checkpoint to resume from, or "last" (with hydra.run.dir of the old run)
test_after_fit: true
job_devices: null     # multirun with a parallel launcher: e.g. [0,1,2,3] -> job n sees GPU n % 4

loss:                 # `name` picks one; each loss keeps its own parameters (sweepable, no clashes)
  name: tversky
  tversky:
    alpha: 0.7        # weight on false negatives (recall matters for thin transparent shards)
    beta: 0.3         # weight on false positives
    smooth: 1.0
  bce:
    pos_weight: null
  dice:
    smooth: 1.0
  bce_dice:
    bce_weight: 1.0
    dice_weight: 1.0

optim:
  name: adam
  lr: 1.0e-4
  weight_decay: 0.0
  scheduler: null

postprocess:
  threshold: ${threshold}
  smooth_sigma: 1.0
  min_hole_area: 64
  min_speck_area: 32
  min_fragment_area: 200
  max_fragments: 0
