"""Rigid 2D registration: closed-form least-squares fit and a trimmed point-to-point ICP."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from reassembly.geometry import apply_transform


def rigid_fit(src: np.ndarray, dst: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Least-squares rotation + translation taking ``src`` onto ``dst`` (paired rows); no reflection.

    In 2D the optimal angle has a closed form (atan2 of the summed cross and dot products of the
    centred pairs), which is cheaper and never flips, unlike a generic SVD/Kabsch step.
    """
    src = np.asarray(src, dtype=float)
    dst = np.asarray(dst, dtype=float)
    w = np.ones(len(src)) if weights is None else np.asarray(weights, dtype=float)
    w = w / w.sum()
    cs = w @ src
    cd = w @ dst
    a = src - cs
    b = dst - cd
    cross = np.sum(w * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]))
    dot = np.sum(w * (a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]))
    theta = np.arctan2(cross, dot)
    c, s = np.cos(theta), np.sin(theta)
    R = np.array([[c, -s], [s, c]])
    T = np.eye(3)
    T[:2, :2] = R
    T[:2, 2] = cd - R @ cs
    return T


def rigid_fit_batch(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised ``rigid_fit`` over a batch (B, n, 2) -> transforms (B, 3, 3) and RMS residuals (B,)."""
    cs = src.mean(axis=1, keepdims=True)
    cd = dst.mean(axis=1, keepdims=True)
    a = src - cs
    b = dst - cd
    cross = np.sum(a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0], axis=1)
    dot = np.sum(a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1], axis=1)
    theta = np.arctan2(cross, dot)
    c, s = np.cos(theta), np.sin(theta)
    T = np.zeros((len(src), 3, 3))
    T[:, 0, 0], T[:, 0, 1], T[:, 1, 0], T[:, 1, 1] = c, -s, s, c
    T[:, 2, 2] = 1.0
    R = T[:, :2, :2]
    T[:, :2, 2] = cd[:, 0] - np.einsum("bij,bj->bi", R, cs[:, 0])
    moved = np.einsum("bij,bnj->bni", R, src) + T[:, None, :2, 2]
    rms = np.sqrt(np.mean(np.sum((moved - dst) ** 2, axis=2), axis=1))
    return T, rms


def point_normals(points: np.ndarray, tree: cKDTree, k: int = 5) -> np.ndarray:
    """Unit normals of a sampled curve from the covariance of each point's k nearest neighbours."""
    k = min(k, len(points))
    _, idx = tree.query(points, k=k)
    nb = points[idx] - points[idx].mean(axis=1, keepdims=True)
    sxx = np.sum(nb[..., 0] ** 2, axis=1)
    syy = np.sum(nb[..., 1] ** 2, axis=1)
    sxy = np.sum(nb[..., 0] * nb[..., 1], axis=1)
    # Principal direction angle of the 2x2 covariance; the normal is perpendicular to it.
    theta = 0.5 * np.arctan2(2 * sxy, sxx - syy)
    return np.column_stack([-np.sin(theta), np.cos(theta)])


_RIDGE = 1e-9 * np.eye(3)  # keeps the step defined on straight edges, where sliding along them is free


def point_to_line_step(src: np.ndarray, dst: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Linearised (small-angle) least-squares step minimising sum(((R p + t - q) . n)^2).

    Written for speed (retrieval's ICP runs it thousands of times a query): J is filled in C order as
    ``np.column_stack`` would lay it out, so ``J.T @ J`` is the same BLAS call, and the two-term row
    sum is the one addition ``np.sum(axis=1)`` makes.
    """
    J = np.empty((len(src), 3))
    J[:, 0] = src[:, 0] * normals[:, 1] - src[:, 1] * normals[:, 0]
    J[:, 1:] = normals
    p = (dst - src) * normals
    r = p[:, 0] + p[:, 1]
    x = np.linalg.solve(J.T @ J + _RIDGE, J.T @ r)
    cth, sth = np.cos(x[0]), np.sin(x[0])
    return np.array([[cth, -sth, x[1]], [sth, cth, x[2]], [0.0, 0.0, 1.0]])


@dataclass
class IcpResult:
    transform: np.ndarray  # 3x3, maps source points onto the target
    rmse: float  # over the inlier correspondences of the last iteration
    n_inliers: int
    iterations: int
    converged: bool


def icp_2d(source: np.ndarray, target: np.ndarray, init: np.ndarray | None = None, max_iter: int = 50,
           tol: float = 1e-7, max_dist: float | None = None, trim_fraction: float = 0.0,
           target_tree: cKDTree | None = None, metric: str = "point_to_line") -> IcpResult:
    """Point-to-point ICP of ``source`` onto ``target``.

    Two robustness knobs, both needed when only part of one set overlaps the other (a fracture
    edge shared with one neighbour, a tactile patch on a long visual contour):
    ``max_dist`` drops correspondences farther than that, ``trim_fraction`` drops the worst
    fraction of the remaining pairs each iteration (trimmed ICP).

    ``metric="point_to_line"`` (default) minimises distances along the target's local normals, so
    a source sampled differently from the target can slide along it to the exact pose;
    point-to-point ICP stalls about half a sample spacing away on sampled curves.
    """
    if metric not in ("point_to_line", "point_to_point"):
        raise ValueError(f"icp_2d: metric must be 'point_to_line' or 'point_to_point', got {metric!r}")
    src = np.asarray(source, dtype=float)
    tree = target_tree if target_tree is not None else cKDTree(np.asarray(target, dtype=float))
    tgt = tree.data
    normals = point_normals(tgt, tree) if metric == "point_to_line" else None
    T = np.eye(3) if init is None else np.asarray(init, dtype=float).copy()
    prev = np.inf
    rmse, n_in, it, converged = np.inf, 0, 0, False
    for it in range(1, max_iter + 1):  # noqa: B007 - the last value is reported
        moved = apply_transform(T, src)
        if max_dist is None:
            d, idx = tree.query(moved, k=1)
            keep = np.ones(len(d), dtype=bool)
        else:  # the bound prunes the tree search; points beyond it come back as inf and are dropped anyway
            d, idx = tree.query(moved, k=1, distance_upper_bound=max_dist * (1 + 1e-9))
            keep = d <= max_dist
        if trim_fraction > 0 and keep.sum() > 3:
            cut = np.quantile(d[keep], 1.0 - trim_fraction)
            keep &= d <= cut
        n_in = int(keep.sum())
        if n_in < 3:
            break
        if normals is None:
            step = rigid_fit(moved[keep], tgt[idx[keep]])
        else:
            step = point_to_line_step(moved[keep], tgt[idx[keep]], normals[idx[keep]])
        T = step @ T
        rmse = float(np.sqrt(np.mean(d[keep] ** 2)))
        if abs(prev - rmse) < tol and np.abs(step[:2, 2]).max() < 1e-6 and abs(step[1, 0]) < 1e-7:
            converged = True
            break
        prev = rmse
    return IcpResult(transform=T, rmse=rmse, n_inliers=n_in, iterations=it, converged=converged)
