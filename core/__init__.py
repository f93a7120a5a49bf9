"""What several layers share and nothing above them owns: the exported models' I/O contracts
(:mod:`core.contracts`) and the segmentation post-processing they decode with (:mod:`core.postprocess`).

numpy + OpenCV only: no torch, no onnxruntime, no Lightning, no bpy, and no import of datagen, training,
reassembly or hardware, so every layer may import it.
"""
