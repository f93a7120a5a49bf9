# python -m training.export_material checkpoint=path/to/best.ckpt [out_dir=...] [exporter=legacy]
# (the older flags still work: --checkpoint CKPT --out DIR --opset N --atol X --exporter NAME)
checkpoint: ???
out_dir: null            # default: <checkpoint dir>/export/<checkpoint stem>
opset: 18
exporter: dynamo         # or legacy (TorchScript: same graph for this network, exports ~5x faster)
parity:                  # a batch mixing has_tactile 1 and 0
  batch: 3
  seed: 0
  atol: 1.0e-4           # on softmax probabilities

hydra:
  run:
    dir: outputs/export_material/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
