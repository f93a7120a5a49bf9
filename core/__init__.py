"""What several layers share and nothing above them owns: the material list (:mod:`core.materials`), the
tactile profile type, its edge rule and the Taxim cache folder (:mod:`core.tactile`), the one bad-input
report of every CLI (:mod:`core.cli`), the exported models' I/O contracts (:mod:`core.contracts`) and the
segmentation post-processing they decode with (:mod:`core.postprocess`).

numpy + OpenCV only: no torch, no onnxruntime, no Lightning, no bpy, and no import of datagen, training,
reassembly, hardware, simworld or benchmarks, so every layer may import it (``tests/test_layers.py`` checks).
"""
