"""What the tactile simulator (datagen) and the tactile reconstruction (reassembly) share: the profile type
one GelSight frame becomes, the one-pixel edge of a contact mask (the simulator's ground truth and the
reconstruction's edge must be the same rule), and where the real Taxim GelSight Mini recordings are cached.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass
class TactileProfile:
    """One reconstructed GelSight frame of a fragment edge.

    All maps share the sensor's processed resolution (H, W), e.g. 240 x 320.
    ``gradient`` is (H, W, 2) holding (dH/dx, dH/dy) in mm per mm, x along columns, y along rows.
    ``height_mm`` is the gel indentation height in millimetres (positive into the gel).
    ``mm_per_px`` converts pixel distances to millimetres.
    ``pose`` optionally places the sensor frame in the fragment's 2D frame: a 3x3 homogeneous
    transform from sensor pixels to fragment millimetres (None when unknown).
    """

    contact_mask: np.ndarray
    edge_mask: np.ndarray
    gradient: np.ndarray
    height_mm: np.ndarray
    mm_per_px: float
    pose: np.ndarray | None = None
    rgb: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        shape = self.contact_mask.shape
        if self.contact_mask.ndim != 2:
            raise ValueError(f"TactileProfile.contact_mask: expected (H, W), got {self.contact_mask.shape}")
        for name in ("edge_mask", "height_mm"):
            if getattr(self, name).shape != shape:
                raise ValueError(f"TactileProfile.{name}: shape {getattr(self, name).shape} != {shape}")
        if self.gradient.shape != (*shape, 2):
            raise ValueError(f"TactileProfile.gradient: shape {self.gradient.shape} != {(*shape, 2)}")
        if not self.mm_per_px > 0:
            raise ValueError(f"TactileProfile.mm_per_px: must be > 0, got {self.mm_per_px}")


def edge_mask(contact: np.ndarray) -> np.ndarray:
    """Contact pixels with a 4-neighbour outside the contact: the one-pixel contact boundary.

    Outside the frame counts as outside the contact, so contact touching the frame edge is boundary there
    too (a binary erosion with the 4-neighbour cross and border value 0, written with numpy shifts).
    """
    contact = np.asarray(contact, dtype=bool)
    if contact.ndim != 2:
        raise ValueError(f"edge_mask: expected an (H, W) mask, got shape {contact.shape}")
    padded = np.pad(contact, 1, constant_values=False)
    interior = (padded[:-2, 1:-1] & padded[2:, 1:-1]) & (padded[1:-1, :-2] & padded[1:-1, 2:])
    return contact & ~interior


def taxim_cache_dir() -> Path:
    """Cache folder of the Taxim GelSight Mini recordings: ``$TRANSFRAG_CACHE/taxim`` or ``~/.cache/transfrag/taxim``.

    reassembly's fetcher writes it; datagen's measured-table optics only reads it (and never downloads).
    """
    root = os.environ.get("TRANSFRAG_CACHE")
    return (Path(root) if root else Path.home() / ".cache" / "transfrag") / "taxim"
