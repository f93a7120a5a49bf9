"""Edge-geometry score s_edge (paper): exp of minus the mean nearest-neighbour distance."""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from reassembly.geometry import apply_transform


def edge_score(E1: np.ndarray, E2: np.ndarray, T: np.ndarray | None = None, scale_mm: float = 1.0) -> float:
    """s_edge(T) = exp(-(1/|E1|) sum_p min_q ||p - T(q)|| / scale) for point sets E1, E2 (mm)."""
    E1 = np.asarray(E1, dtype=float)
    E2 = np.asarray(E2, dtype=float) if T is None else apply_transform(T, E2)
    if len(E1) == 0 or len(E2) == 0:
        return 0.0
    d, _ = cKDTree(E2).query(E1, k=1)
    return float(np.exp(-d.mean() / scale_mm))


def edge_score_from_distances(d: np.ndarray, scale_mm: float = 1.0) -> float:
    """s_edge from precomputed nearest-neighbour distances (used inside the search loop)."""
    return float(np.exp(-np.mean(d) / scale_mm)) if len(d) else 0.0
