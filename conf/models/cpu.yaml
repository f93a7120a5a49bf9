# make models ARGS="--preset cpu": the CPU recipe at the sizes issue 14 asks for. What a user runs for HOURS
# on a CPU machine (not measured in CI or by the tests; `python -m training.models_chain --preset cpu`).
#   dataset: 1,500 fast-preset renders at 320x240 (~3.8 s/img with two shards on 2 cores: about 95 min);
#   tactile: up to 3 material-aware frames per fragment (~0.25 s/frame, two workers);
#   each network capped by trainer.max_time (segmenter 3 h, contact U-Net 45 min, material classifier 1 h);
#   a killed training stage resumes from its latest epoch when the chain is rerun.
# From scratch (no pretrained weights can be fetched): lr 1e-3 decayed over the clock budget for the segmenter
# (lr 1e-4 is a fine-tuning lr, docs/training.md), experiment=material_scratch for the classifier.
# Overrides as in quick.yaml; the chain sets paths, seed and the test/export switches.
name: cpu
note: null                    # a real recipe: its metrics are reported as measured
seed: 0

dataset:                      # training: catalogue backgrounds 0-139 and environments 0-99 only
  generate: [preset=fast, num_images=1500, "resolution=[320,240]", "background.ids=[0,139]", "environment.ids=[0,99]"]
  test_sets:                  # scored whole by the segmenter's evaluate stage (seeds: the chain's + 1, + 2)
    synthetic: [num_images=150]                                       # held-out scenes, same distribution
    backgrounds: [num_images=150, "background.ids=[140,159]", "environment.ids=[100,119]"]  # never trained on

tactile:
  args: [contacts_per_edge=2, max_frames_per_fragment=3, material_model=true, workers=2]   # ~15k frames, ~35 min

segmenter:                    # MobileNetV3-L + plain decoder: from scratch it led EfficientNet-B0 at 40 min (val IoU 0.58
  experiment: paper_mobilenet # vs 0.52, docs/training.md), several times cheaper per CPU step than TransFragNet, whose
  # recipe is the same with experiment: paper (the table-I comparison). cosine_time decays over the 3 h budget.
  args: [trainer=cpu, logger=csv, data.batch_size=8, data.num_workers=2, optim.lr=1.0e-3, optim.scheduler=cosine_time,
         trainer.max_epochs=100000, "+trainer.max_time=00:03:00:00"]
  checkpoint: best            # by val IoU
  export: {exporter: dynamo, opset: 19}

contact_unet:                 # 120x160 input (the frame halved): held-out IoU 0.971 vs 0.963 at 240x320 in the same
  experiment: tactile_paper   # 35 min on 830 frames (docs/training.md), at a quarter of the cost per frame
  args: [trainer=cpu, logger=csv, model.width_mult=0.25, "input_size=[120,160]", data.batch_size=8,
         data.num_workers=0, trainer.max_epochs=1000, "+trainer.max_time=00:00:45:00"]
  checkpoint: best
  export: {exporter: legacy, opset: 19}

material:
  experiment: material_scratch
  args: [trainer=cpu, logger=csv, visual_size=96, data.batch_size=16, trainer.max_epochs=1000,
         "+trainer.max_time=00:01:00:00"]
  checkpoint: best
  export: {exporter: legacy, opset: 18}
