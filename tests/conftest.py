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
