"""Re-export of :mod:`core.postprocess` (moved there so the rig need not import training, issue 16)."""
from __future__ import annotations

from core.postprocess import (
    Fragment,
    PostprocessParams,
    clean_mask,
    extract_fragments,
    fill_small_holes,
    longest_chord,
    overlay,
    postprocess,
    remove_small_components,
    smooth_probability,
)

__all__ = ["Fragment", "PostprocessParams", "clean_mask", "extract_fragments", "fill_small_holes",
           "longest_chord", "overlay", "postprocess", "remove_small_components", "smooth_probability"]
