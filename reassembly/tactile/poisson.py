"""Height from a gradient field: least-squares integration with a DCT Neumann Poisson solver.

Discretisation (why it matters): the 5-point Laplacian with half-sample mirrored (Neumann)
boundaries is diagonalised exactly by the type-II DCT, with eigenvalues
``2 cos(pi u / N) - 2`` for frequency indices ``u = 0 .. N-1``.  The divergence must use the
matching stencil: heights live on pixel centres, gradients on the faces between them, and the
divergence is the backward difference of the face gradients with zero flux through the outer
faces.  With that pairing the solver is the exact least-squares integrator, so gradients made by
forward differences of any height map are integrated back to that map to machine precision.

Using indices ``1 .. N`` instead (as some public GelSight SDKs do) shifts every eigenvalue up,
which over-damps low frequencies and makes dents visibly too shallow; the tests check this.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from scipy.fft import dctn, idctn

from reassembly.tactile.errors import TactileInputError

Stencil = Literal["central", "forward"]


def _face_gradients(gx: np.ndarray, gy: np.ndarray, stencil: Stencil) -> tuple[np.ndarray, np.ndarray]:
    """Gradients on the interior faces: fx[:, j] ~ H[:, j+1] - H[:, j], fy[i, :] ~ H[i+1] - H[i]."""
    if stencil == "forward":
        # Already face values; the last column / row would be the outer face and carries no flux.
        return gx[:, :-1], gy[:-1, :]
    if stencil == "central":
        # Point samples of the derivative at pixel centres (photometric stereo gives these):
        # the trapezoid average is the face difference, exact for quadratic surfaces.
        return 0.5 * (gx[:, :-1] + gx[:, 1:]), 0.5 * (gy[:-1, :] + gy[1:, :])
    raise TactileInputError(f"poisson_dct.stencil: expected 'central' or 'forward', got {stencil!r}")


def divergence(gx: np.ndarray, gy: np.ndarray, stencil: Stencil = "central") -> np.ndarray:
    """Backward-difference divergence of the face gradients, zero flux through the outer faces."""
    fx, fy = _face_gradients(gx, gy, stencil)
    h, w = gx.shape
    div = np.zeros((h, w), dtype=np.float64)
    div[:, :-1] += fx
    div[:, 1:] -= fx
    div[:-1, :] += fy
    div[1:, :] -= fy
    return div


def laplacian_eigenvalues(h: int, w: int, first_index: int = 0) -> np.ndarray:
    """Eigenvalues of the Neumann 5-point Laplacian in DCT-II space (first_index=1 reproduces the SDK bug)."""
    u = np.arange(first_index, first_index + h)[:, None]
    v = np.arange(first_index, first_index + w)[None, :]
    return (2.0 * np.cos(np.pi * u / h) - 2.0) + (2.0 * np.cos(np.pi * v / w) - 2.0)


def poisson_dct(
    gx: np.ndarray,
    gy: np.ndarray,
    spacing: float = 1.0,
    stencil: Stencil = "central",
    first_index: int = 0,
) -> np.ndarray:
    """Integrate (gx, gy) = (dH/dx, dH/dy) into a zero-mean height map H (H, W).

    ``gx`` runs along columns (x), ``gy`` along rows (y), both in height units per ``spacing``
    units (e.g. mm per mm with ``spacing`` = mm per pixel gives H in mm).  ``stencil`` says how
    the gradients were sampled ("central": point samples at pixel centres; "forward": face
    differences H[j+1]-H[j]).  ``first_index`` exists only to reproduce the 1..N frequency bug in
    tests; leave it at 0.  The result has zero mean, the constant being unobservable.
    """
    gx = np.asarray(gx, dtype=np.float64)
    gy = np.asarray(gy, dtype=np.float64)
    if gx.ndim != 2 or gx.shape != gy.shape:
        raise TactileInputError(
            f"poisson_dct.gx/gy: expected two equal (H, W) arrays, got {gx.shape}, {gy.shape}"
        )
    if min(gx.shape) < 2:
        raise TactileInputError(f"poisson_dct.gx: need at least 2x2 pixels, got {gx.shape}")
    if not spacing > 0:
        raise TactileInputError(f"poisson_dct.spacing: must be > 0, got {spacing}")
    f = divergence(gx * spacing, gy * spacing, stencil)
    f_hat = dctn(f, type=2, norm="ortho", workers=1)
    lam = laplacian_eigenvalues(*gx.shape, first_index=first_index)
    if first_index == 0:
        lam[0, 0] = 1.0  # DC is free under Neumann conditions; set it to zero below
    h_hat = f_hat / lam
    if first_index == 0:
        h_hat[0, 0] = 0.0
    return idctn(h_hat, type=2, norm="ortho", workers=1)
