"""The rig must never import torch, bpy or Lightning (design card: a thin hardware package)."""
from __future__ import annotations

import subprocess
import sys

MODULES = ["hardware", "hardware.runtime", "hardware.rig", "hardware.config", "hardware.safety", "hardware.table",
           "hardware.planners", "hardware.grippers", "hardware.detection", "reassembly.planning",
           "hardware.drivers.ag95", "hardware.drivers.ur5", "hardware.drivers.gelsight_mini",
           "hardware.drivers.realsense", "hardware.calibration.handeye", "hardware.calibration.store",
           "hardware.sim.world", "hardware.sim.kinematics", "hardware.perception.onnx_models", "hardware.cli",
           "hardware.demo", "hardware.sim.oracle", "hardware.sim.report",
           "datagen.tactile_sim", "training.postprocess", "reassembly.tactile", "reassembly.assembly",
           "reassembly.database", "reassembly.retrieval"]


def test_no_heavy_imports():
    code = ("import sys, importlib\n"
            f"for m in {MODULES!r}: importlib.import_module(m)\n"
            "bad = [m for m in ('torch', 'bpy', 'lightning', 'pytorch_lightning') if m in sys.modules]\n"
            "assert not bad, bad\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
