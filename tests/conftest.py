"""Shared pytest fixtures and marker handling."""
from __future__ import annotations

import importlib.util

import numpy as np
import pytest


def _has(module: str) -> bool:
    return importlib.util.find_spec(module) is not None


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    # Blender tests need bpy; say so plainly instead of failing at import time.
    if _has("bpy"):
        return
    skip = pytest.mark.skip(reason="bpy is not installed (pip install -e '.[datagen]')")
    for item in items:
        if "blender" in item.keywords:
            item.add_marker(skip)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


@pytest.fixture
def bench_module():
    """Load a ``benchmarks/`` script as a module: ``bench_module("bench_demo_seeds")``. Each call reads it
    afresh, and its ``common`` too, so a test's TRANSFRAG_BENCH_RESULTS takes effect."""
    import sys
    from pathlib import Path

    bench = Path(__file__).resolve().parents[1] / "benchmarks"

    def load(name: str):
        sys.path.insert(0, str(bench))
        sys.modules.pop("common", None)
        spec = importlib.util.spec_from_file_location(name, bench / f"{name}.py")
        mod = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = mod  # dataclasses look their module up there
        spec.loader.exec_module(mod)
        return mod

    return load
