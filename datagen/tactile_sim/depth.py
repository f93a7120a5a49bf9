"""Surface depth of a mesh as seen from the gel plane: an orthographic z-buffer rasteriser.

Triangles are rasterised in numpy, grouped by their pixel bounding-box size so that small
triangles (most of a fine mesh) go through one broadcast per group and only the few large ones
are looped over.  This keeps a 320 x 240 frame well under 0.1 s without embree.
"""

from __future__ import annotations

import numpy as np
import trimesh

from datagen.tactile_sim.contact import Contact, sensor_axes
from datagen.tactile_sim.sensor import MINI, SensorSpec

_BUCKETS = (1, 2, 4, 8, 16, 32)


def mesh_to_sensor_mm(mesh: trimesh.Trimesh, contact: Contact) -> np.ndarray:
    """Vertices in the sensor frame, mm: x/y in the gel plane (centred on the contact), z along the press."""
    axes = sensor_axes(contact.direction, contact.rotation_rad)
    return (np.asarray(mesh.vertices, dtype=np.float64) - np.asarray(contact.point)) @ axes.T * 1000.0


def rasterize_depth(vertices_mm: np.ndarray, faces: np.ndarray, sensor: SensorSpec = MINI) -> np.ndarray:
    """Smallest z of the surface under each pixel centre (inf where no triangle covers it)."""
    h, w = sensor.shape
    depth = np.full(h * w, np.inf)
    tri = vertices_mm[faces]  # (T, 3, 3)
    col = tri[..., 0] / sensor.mm_per_px + (w - 1) / 2.0
    row = tri[..., 1] / sensor.mm_per_px + (h - 1) / 2.0
    z = tri[..., 2]
    c0 = np.clip(np.ceil(col.min(1)), 0, w).astype(np.int64)
    c1 = np.clip(np.floor(col.max(1)), -1, w - 1).astype(np.int64)
    r0 = np.clip(np.ceil(row.min(1)), 0, h).astype(np.int64)
    r1 = np.clip(np.floor(row.max(1)), -1, h - 1).astype(np.int64)
    # Screen-space edge functions; orthographic projection makes z affine in (col, row).
    area = (col[:, 1] - col[:, 0]) * (row[:, 2] - row[:, 0]) - (col[:, 2] - col[:, 0]) * (
        row[:, 1] - row[:, 0]
    )
    live = (c1 >= c0) & (r1 >= r0) & (np.abs(area) > 1e-12)
    size = np.maximum(c1 - c0, r1 - r0) + 1
    lo = 0
    for k in (*_BUCKETS, None):
        sel = np.flatnonzero(live & (size > lo) & ((size <= k) if k is not None else True))
        if k is None:
            for t in sel:  # large triangles: one full bbox each
                _raster_group(
                    depth,
                    col[t : t + 1],
                    row[t : t + 1],
                    z[t : t + 1],
                    area[t : t + 1],
                    c0[t : t + 1],
                    r0[t : t + 1],
                    c1[t : t + 1],
                    r1[t : t + 1],
                    int(size[t]),
                    w,
                )
        elif sel.size:
            _raster_group(
                depth, col[sel], row[sel], z[sel], area[sel], c0[sel], r0[sel], c1[sel], r1[sel], k, w
            )
        if k is not None:
            lo = k
    return depth.reshape(h, w)


def _raster_group(
    depth: np.ndarray,
    col: np.ndarray,
    row: np.ndarray,
    z: np.ndarray,
    area: np.ndarray,
    c0: np.ndarray,
    r0: np.ndarray,
    c1: np.ndarray,
    r1: np.ndarray,
    k: int,
    w: int,
) -> None:
    """Rasterise triangles whose bounding box fits in k x k pixels into ``depth`` (flat, in place)."""
    off = np.arange(k)
    pc = c0[:, None, None] + off[None, None, :]  # (T, 1, k)
    pr = r0[:, None, None] + off[None, :, None]  # (T, k, 1)
    inside_box = (pc <= c1[:, None, None]) & (pr <= r1[:, None, None])

    def edge(a: int, b: int) -> np.ndarray:
        return (col[:, b] - col[:, a])[:, None, None] * (pr - row[:, a, None, None]) - (
            row[:, b] - row[:, a]
        )[:, None, None] * (pc - col[:, a, None, None])

    inv = 1.0 / area[:, None, None]
    l0 = edge(1, 2) * inv
    l1 = edge(2, 0) * inv
    l2 = 1.0 - l0 - l1
    eps = -1e-9  # shared edges must be covered by at least one triangle: no cracks in a watertight mesh
    hit = inside_box & (l0 >= eps) & (l1 >= eps) & (l2 >= eps)
    zz = l0 * z[:, 0, None, None] + l1 * z[:, 1, None, None] + l2 * z[:, 2, None, None]
    idx = np.broadcast_to(pr * w + pc, hit.shape)[hit]
    np.minimum.at(depth, idx, zz[hit])


def penetration_from_mesh(
    mesh: trimesh.Trimesh, contact: Contact, sensor: SensorSpec = MINI
) -> tuple[np.ndarray, np.ndarray]:
    """Object penetration into the gel (mm) for the press, and the raw depth map it came from.

    The gel plane advances along the press direction until it first touches the surface inside
    the field of view, then ``contact.depth_mm`` further; each pixel is indented by how far the
    surface there lies inside the plane, so it never exceeds the press depth.
    """
    verts = mesh_to_sensor_mm(mesh, contact)
    depth = rasterize_depth(verts, np.asarray(mesh.faces), sensor)
    finite = np.isfinite(depth)
    if not finite.any():
        raise ValueError(
            "penetration_from_mesh: the mesh does not cover the sensor's field of view at this contact"
        )
    first = depth[finite].min()
    pen = np.where(finite, np.clip(contact.depth_mm - (depth - first), 0.0, contact.depth_mm), 0.0)
    return pen, depth
