"""Per-pixel photometric stereo: gel normals and gradients from three colour channels.

Sign conventions (shared with ``datagen.tactile_sim``): x runs along image columns, y along
rows, heights H are positive into the gel, and the gel normal is n ~ (-dH/dx, -dH/dy, 1).
Hence G = (dH/dx, dH/dy) = (-nx/nz, -ny/nz), as in the paper.  The light matrix S holds one row
per camera channel (R, G, B): the channel's response to the normal.
"""

from __future__ import annotations

import numpy as np

from reassembly.tactile.errors import TactileInputError

FLAT_NORMAL = np.array([0.0, 0.0, 1.0])


def photometric_stereo(
    rgb_or_diff: np.ndarray,
    mask: np.ndarray | None,
    light_matrix: np.ndarray,
    flat_normal: np.ndarray | None = FLAT_NORMAL,
    min_nz: float = 0.15,
) -> np.ndarray:
    """Least-squares solve S n = I at each masked pixel and return G (H, W, 2) = (dH/dx, dH/dy).

    ``rgb_or_diff`` is (H, W, 3) float.  By default it is a background-normalised difference
    image (frame / background - 1), for which the model is I = S (n - n_flat): the background
    frame already holds the response of the flat gel, so ``flat_normal`` is added back after the
    solve.  Pass ``flat_normal=None`` to use raw intensities, I = S n, as written in the paper.
    Pixels outside ``mask`` (None = everywhere) get zero gradient; ``min_nz`` bounds the slope so
    a noisy, grazing normal cannot blow the gradient up.
    """
    img = np.asarray(rgb_or_diff, dtype=np.float64)
    if img.ndim != 3 or img.shape[2] != 3:
        raise TactileInputError(f"photometric_stereo.rgb_or_diff: expected (H, W, 3), got {img.shape}")
    s = np.asarray(light_matrix, dtype=np.float64)
    if s.ndim != 2 or s.shape[0] != 3 or s.shape[1] != 3:
        raise TactileInputError(f"photometric_stereo.light_matrix: expected (3, 3), got {s.shape}")
    h, w = img.shape[:2]
    if mask is None:
        mask = np.ones((h, w), dtype=bool)
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != (h, w):
        raise TactileInputError(f"photometric_stereo.mask: shape {mask.shape} != image {(h, w)}")
    grad = np.zeros((h, w, 2), dtype=np.float64)
    if not mask.any():
        return grad
    # pinv gives the least-squares solution and stays defined for a badly conditioned calibration.
    s_pinv = np.linalg.pinv(s)
    n = img[mask] @ s_pinv.T
    if flat_normal is not None:
        n = n + np.asarray(flat_normal, dtype=np.float64)
    nz = np.maximum(n[:, 2], min_nz)
    grad[mask, 0] = -n[:, 0] / nz
    grad[mask, 1] = -n[:, 1] / nz
    return grad
