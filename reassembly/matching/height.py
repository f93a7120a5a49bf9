"""Height-extrema complementarity score S_height (paper): peaks of one side meet troughs of the other."""
from __future__ import annotations

import numpy as np
from scipy.ndimage import uniform_filter1d
from scipy.signal import find_peaks
from scipy.spatial import cKDTree


def profile_extrema(heights: np.ndarray, k: int = 3, prominence: float = 0.2,
                    smooth: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the ``k`` most prominent local maxima and minima of a 1-D height profile.

    ``prominence`` is relative to the profile's range, so the rule is unit-free. A light box
    smoothing keeps sensor noise from creating extrema. Non-finite samples are ignored.
    """
    h = np.asarray(heights, dtype=float)
    finite = np.nonzero(np.isfinite(h))[0]
    if len(finite) < 3:
        return np.zeros(0, int), np.zeros(0, int)
    hf = uniform_filter1d(h[finite], size=max(smooth, 1), mode="nearest")
    rng = float(hf.max() - hf.min())
    if rng <= 0:
        return np.zeros(0, int), np.zeros(0, int)
    out = []
    for sign in (1.0, -1.0):
        idx, props = find_peaks(sign * hf, prominence=prominence * rng)
        if len(idx) == 0:  # a monotone profile still has a global extremum
            idx, prom = np.array([int(np.argmax(sign * hf))]), np.array([rng])
        else:
            prom = props["prominences"]
        out.append(finite[idx[np.argsort(-prom)][:k]])
    return out[0], out[1]


def complementary_distance(max1: np.ndarray, min1: np.ndarray, max2: np.ndarray, min2: np.ndarray) -> float:
    """d = min(dist(p_max^1, T p_min^2), dist(p_min^1, T p_max^2)); each dist is the mean over the
    first set of the nearest point of the second, so several extrema per side can be used.
    Inputs are (n, 2) positions already in one frame; inf when a pairing has an empty side."""

    def mean_nn(a: np.ndarray, b: np.ndarray) -> float:
        if len(a) == 0 or len(b) == 0:
            return np.inf
        return float(cKDTree(b).query(a, k=1)[0].mean())

    return min(mean_nn(max1, min2), mean_nn(min1, max2))


def height_range_ratio(h1: np.ndarray, h2: np.ndarray) -> float:
    """rho = min(r1, r2) / max(r1, r2) with r the range of the finite heights."""
    r = []
    for h in (h1, h2):
        f = np.asarray(h, dtype=float)
        f = f[np.isfinite(f)]
        r.append(float(f.max() - f.min()) if len(f) else 0.0)
    return min(r) / max(r) if max(r) > 0 else 0.0


def height_score(d: float, rho: float, alpha: float, delta: float) -> float:
    """S_height = alpha / (1 + d / delta) + (1 - alpha) * rho."""
    first = 0.0 if not np.isfinite(d) else alpha / (1.0 + d / delta)
    return float(first + (1.0 - alpha) * rho)
