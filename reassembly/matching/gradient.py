"""Local gradient score S_grad (paper): orientation histograms and dominant angles around edge points."""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from reassembly.geometry import wrap_angle


def orientation_histogram(gradients: np.ndarray, n_bins: int = 16) -> tuple[np.ndarray, float]:
    """Magnitude-weighted histogram of gradient angles over [-pi, pi), normalised to sum 1, and the
    dominant angle. All-zero input gives a zero histogram.

    Votes are split linearly between the two nearest bin centres and the dominant angle is the
    parabolic peak of the fullest bin: with hard bins a field rotated by a few degrees can jump a
    whole bin (22.5 deg for 16 bins) and the score would be dominated by binning, not by the data.
    """
    g = np.asarray(gradients, dtype=float).reshape(-1, 2)
    g = g[np.all(np.isfinite(g), axis=1)]
    ang = np.arctan2(g[:, 1], g[:, 0])
    mag = np.hypot(g[:, 0], g[:, 1])
    width = 2 * np.pi / n_bins
    pos = (ang + np.pi) / width - 0.5  # in bin-centre units
    lo = np.floor(pos).astype(int)
    frac = pos - lo
    h = np.bincount(lo % n_bins, weights=mag * (1 - frac), minlength=n_bins)
    h += np.bincount((lo + 1) % n_bins, weights=mag * frac, minlength=n_bins)
    total = h.sum()
    if total <= 0:
        return np.zeros(n_bins), 0.0
    h = h / total
    k = int(np.argmax(h))
    left, mid, right = h[(k - 1) % n_bins], h[k], h[(k + 1) % n_bins]
    denom = left - 2 * mid + right
    offset = 0.5 * (left - right) / denom if denom < 0 else 0.0
    return h, float(wrap_angle(-np.pi + (k + 0.5 + offset) * width))


def angle_difference(a: float | np.ndarray, b: float | np.ndarray) -> float | np.ndarray:
    """|a - b| on the circle, in [0, pi]."""
    d = np.abs(np.mod(np.asarray(a) - np.asarray(b) + np.pi, 2 * np.pi) - np.pi)
    return d if np.ndim(d) else float(d)


def local_gradient_score(h1: np.ndarray, phi1: float, h2: np.ndarray, phi2: float, sigma_phi: float,
                         sigma_h: float) -> float:
    """s_grad(p, T(p)) = exp(-|phi1* - phi2*| / sigma_phi - ||h1 - h2||_2 / sigma_h)."""
    return float(np.exp(-angle_difference(phi1, phi2) / sigma_phi - np.linalg.norm(h1 - h2) / sigma_h))


def _peak_angles(h: np.ndarray, n_bins: int) -> np.ndarray:
    """Dominant angle of each (normalised) histogram row: the parabolic peak of its fullest bin."""
    width = 2 * np.pi / n_bins
    k = np.argmax(h, axis=1)
    rows = np.arange(len(h))
    left, mid, right = h[rows, (k - 1) % n_bins], h[rows, k], h[rows, (k + 1) % n_bins]
    denom = left - 2 * mid + right
    with np.errstate(invalid="ignore", divide="ignore"):
        offset = np.where(denom < 0, 0.5 * (left - right) / np.where(denom < 0, denom, 1.0), 0.0)
    return wrap_angle(-np.pi + (k + 0.5 + offset) * width)


def window_histograms(points: np.ndarray, gradients: np.ndarray, centres: np.ndarray, radius: float,
                      n_bins: int = 16, tree: cKDTree | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Histograms and dominant angles of the gradients of ``points`` within ``radius`` of each centre.

    Returns (hists (m, n_bins), dominant angles (m,), valid (m,)); a window is valid when it holds
    at least one finite, non-zero gradient. The same numbers as ``orientation_histogram`` per window,
    computed for all windows at once (each point's two bin votes once, summed per window by one
    bincount): the per-window loop was half of the matcher's time.
    """
    tree = tree or cKDTree(points)
    m = len(centres)
    g = np.asarray(gradients, dtype=float).reshape(-1, 2)
    finite = np.all(np.isfinite(g), axis=1)
    g = np.where(finite[:, None], g, 0.0)
    ang = np.arctan2(g[:, 1], g[:, 0])
    mag = np.hypot(g[:, 0], g[:, 1])
    width = 2 * np.pi / n_bins
    pos = (ang + np.pi) / width - 0.5
    lo = np.floor(pos).astype(int)
    frac = pos - lo
    nbs = tree.query_ball_point(centres, r=radius) if m else []
    counts = np.fromiter((len(nb) for nb in nbs), dtype=int, count=m)
    hists = np.zeros((m, n_bins))
    if counts.sum() > 0:
        pts = np.concatenate([np.asarray(nb, dtype=int) for nb in nbs if nb])
        win = np.repeat(np.arange(m), counts)
        size = m * n_bins
        hists = (np.bincount(win * n_bins + lo[pts] % n_bins, weights=mag[pts] * (1 - frac[pts]), minlength=size)
                 + np.bincount(win * n_bins + (lo[pts] + 1) % n_bins, weights=mag[pts] * frac[pts],
                               minlength=size)).reshape(m, n_bins)
    total = hists.sum(axis=1)
    valid = total > 0
    hists = np.where(valid[:, None], hists / np.where(valid, total, 1.0)[:, None], 0.0)
    phis = np.where(valid, _peak_angles(hists, n_bins), 0.0) if m else np.zeros(0)
    return hists, phis, valid


def gradient_score(P1: np.ndarray, G1: np.ndarray, P2: np.ndarray, G2: np.ndarray, pairs: np.ndarray,
                   radius: float, sigma_phi: float, sigma_h: float, n_bins: int = 16,
                   one_sided_as_mismatch: bool = True) -> float | None:
    """S_grad over corresponding edge points: mean of s_grad over ``pairs`` (k, 2) = (index in P1, index in P2).

    P2/G2 must already be in P1's frame (points moved by T, gradients rotated by T). Returns None
    when no pair has valid gradient windows on both sides (e.g. vision-only contours).
    """
    if len(pairs) == 0:
        return None
    h1, f1, v1 = window_histograms(P1, G1, P1[pairs[:, 0]], radius, n_bins)
    h2, f2, v2 = window_histograms(P2, G2, P2[pairs[:, 1]], radius, n_bins)
    ok = v1 & v2
    if not ok.any():
        return None
    dphi = angle_difference(f1[ok], f2[ok])
    dh = np.linalg.norm(h1[ok] - h2[ok], axis=1)
    # Windows valid on one side only count as a mismatch (score 0) by default: touched edge against an
    # untouched one is evidence against the pose. False averages over the two-sided windows only, the
    # paper's reading (its E1, E2 are both tactile, so every correspondence has data on both sides).
    n = (v1 | v2).sum() if one_sided_as_mismatch else ok.sum()
    return float(np.sum(np.exp(-dphi / sigma_phi - dh / sigma_h)) / max(n, 1))
