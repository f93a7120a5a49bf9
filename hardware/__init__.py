"""Thin rig package: drivers, safety envelope, calibration, simulated rig and the figure-12 runtime loop.

It runs exported models only (ONNX Runtime); it must never import torch, bpy or Lightning
(tests/hardware/test_hw_imports.py checks).  See docs/hardware.md.
"""
