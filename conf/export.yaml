# python -m training.export checkpoint=path/to/best.ckpt [out_dir=...] [deform_impl=grid_sample]
checkpoint: ???
out_dir: null            # default: <checkpoint dir>/export/<checkpoint stem>
opset: 19                # 19 is the first opset with DeformConv (torchvision.ops.deform_conv2d)
deform_impl: torchvision # grid_sample: same weights, exports as GridSample for runtimes without DeformConv
threshold: null          # null: the checkpoint's threshold
postprocess: null        # null: the checkpoint's post-processing parameters; or a mapping of overrides
parity:
  batch: 2               # a dynamic-batch check: parity runs at batch != 1
  seed: 0
  atol: 1.0e-3           # on probabilities
  max_mask_disagreement: 0.001   # fraction of pixels whose thresholded mask differs

hydra:
  run:
    dir: outputs/export/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
