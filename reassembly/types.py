"""Data types shared by the tactile reconstruction and the contour / matching algorithms.

The material list and the tactile profile live in :mod:`core` (datagen builds profiles too); they are
re-exported here so reassembly's own modules keep one import for its types.
"""
from __future__ import annotations

from core.materials import MATERIALS
from core.tactile import TactileProfile

__all__ = ["MATERIALS", "TactileProfile"]
