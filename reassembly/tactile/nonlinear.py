"""Nonlinear colour(+position) -> gel normal model for real sensors, fitted from ball presses.

A real GelSight Mini is not a linear light matrix: its LEDs sit close to the gel, each pixel sees
them from its own direction, and the response saturates and bends with slope (the linear fit to
real presses leaves an RMS residual of 0.17 in I/B - 1 and reconstructs 2-3x too deep).  The GelSight
community maps (colour, position) -> gradient with a per-pixel table or a small network; we use a
polynomial regression, which is the same idea with a smooth, closed-form (numpy least squares) fit:

    n - e_z = C^T phi(D, u, v),   phi = monomials of D = I/B - 1 up to ``degree``
                                         x monomials of (u, v) in [-1, 1] up to ``position_degree``

and G = (-nx/nz, -ny/nz).  Predicting the normal rather than the gradient keeps the target bounded at
steep slopes, and because the monomials include D itself the model contains the linear light matrix
exactly: on the simulator (D = S (n - e_z)) it recovers the same normals as the linear inverse.
"""

from __future__ import annotations

from itertools import combinations_with_replacement

import numpy as np

from reassembly.tactile.errors import TactileInputError


def _exponents(n_vars: int, degree: int) -> list[tuple[int, ...]]:
    """Exponent tuples of all monomials of ``n_vars`` variables up to ``degree`` (constant first)."""
    out = []
    for d in range(degree + 1):
        for combo in combinations_with_replacement(range(n_vars), d):
            e = [0] * n_vars
            for k in combo:
                e[k] += 1
            out.append(tuple(e))
    return out


def n_features(degree: int, position_degree: int) -> int:
    return len(_exponents(3, degree)) * len(_exponents(2, position_degree))


def position_grid(shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """(u, v) in [-1, 1] at pixel centres, x along columns."""
    h, w = shape
    v, u = np.meshgrid(np.linspace(-1, 1, h), np.linspace(-1, 1, w), indexing="ij")
    return u, v


def features(diff: np.ndarray, u: np.ndarray, v: np.ndarray, degree: int, position_degree: int,
             scale: float) -> np.ndarray:
    """phi (N, F) for N samples: diff (N, 3), u, v (N,); D is divided by ``scale`` to keep terms O(1)."""
    d = np.asarray(diff, dtype=np.float64) / scale
    cols_d = [np.prod([d[:, k] ** e[k] for k in range(3)], axis=0) for e in _exponents(3, degree)]
    uv = np.stack([u, v], axis=1)
    cols_p = [uv[:, 0] ** e[0] * uv[:, 1] ** e[1] for e in _exponents(2, position_degree)]
    return np.stack([cd * cp for cd in cols_d for cp in cols_p], axis=1)


def check_poly(poly: dict, source: str) -> dict:
    """Validated copy of a calibration's ``poly`` block (degree, position_degree, scale, coef)."""
    if not isinstance(poly, dict):
        raise TactileInputError(f"{source}: poly: expected an object")
    out = {}
    for key, lo, hi in (("degree", 1, 5), ("position_degree", 0, 3)):
        val = poly.get(key)
        if isinstance(val, bool) or not isinstance(val, int) or not lo <= val <= hi:
            raise TactileInputError(f"{source}: poly.{key}: expected an integer in [{lo}, {hi}], got {val!r}")
        out[key] = val
    scale = poly.get("scale")
    if isinstance(scale, bool) or not isinstance(scale, int | float) or not np.isfinite(scale) or scale <= 0:
        raise TactileInputError(f"{source}: poly.scale: expected a finite number > 0, got {scale!r}")
    out["scale"] = float(scale)
    try:
        coef = np.asarray(poly.get("coef"), dtype=np.float64)
    except (TypeError, ValueError):
        raise TactileInputError(f"{source}: poly.coef: not a numeric array") from None
    want = (n_features(out["degree"], out["position_degree"]), 3)
    if coef.shape != want:
        raise TactileInputError(f"{source}: poly.coef: expected shape {want}, got {coef.shape}")
    if not np.isfinite(coef).all():
        raise TactileInputError(f"{source}: poly.coef: contains NaN or inf")
    if not np.any(coef):
        raise TactileInputError(f"{source}: poly.coef: all zero (no model)")
    out["coef"] = coef
    return out


def poly_gradient(diff: np.ndarray, mask: np.ndarray, poly: dict, min_nz: float = 0.15) -> np.ndarray:
    """G (H, W, 2) from the polynomial normal model at ``mask`` pixels; zero elsewhere."""
    h, w = diff.shape[:2]
    grad = np.zeros((h, w, 2), dtype=np.float64)
    if not mask.any():
        return grad
    u, v = position_grid((h, w))
    phi = features(diff[mask], u[mask], v[mask], poly["degree"], poly["position_degree"], poly["scale"])
    n = phi @ poly["coef"]
    n[:, 2] += 1.0
    nz = np.maximum(n[:, 2], min_nz)
    grad[mask, 0] = -n[:, 0] / nz
    grad[mask, 1] = -n[:, 1] / nz
    return grad


def fit_poly(diff: np.ndarray, u: np.ndarray, v: np.ndarray, target: np.ndarray, degree: int,
             position_degree: int, ridge: float = 1e-6) -> tuple[dict, float]:
    """Least-squares fit of ``target`` (N, 3) = n - e_z; returns (poly block, RMS residual)."""
    scale = float(np.percentile(np.abs(diff), 99)) or 1.0
    phi = features(diff, u, v, degree, position_degree, scale)
    # A small ridge keeps the rarely excited high-order terms from blowing up outside the data.
    gram = phi.T @ phi
    lam = ridge * np.trace(gram) / gram.shape[0]
    coef = np.linalg.solve(gram + lam * np.eye(gram.shape[0]), phi.T @ target)
    rms = float(np.sqrt(np.mean((phi @ coef - target) ** 2)))
    return {"degree": degree, "position_degree": position_degree, "scale": scale, "coef": coef}, rms
