"""Voronoi cell fracture of a ParametricObject with manifold3d booleans (no Blender).

Algorithm (complete mode)
-------------------------
Seeds are drawn on the object's surface (area weighted, so every cell hits material even for a
thin shell) and jittered by ``seed_noise`` x object size. Cells are carved off one after another:
with R the not-yet-assigned material, piece k is ``R ∩ H(k,j)`` over all later seeds j, where
H(k, j) is the half-space on k's side of the (possibly jagged) k/j bisector, and R becomes
``R − piece``. Because the very same cutting solid is used for the piece and for what remains,
neighbouring fragments share identical cut surfaces and the pieces tile the object exactly
(margin 0) even when the cuts are non-planar -- independent jagged bisectors per cell would leave
gaps or overlaps at cell corners. With planar cuts this is exactly the Voronoi partition.
Each cell's material is then split into connected parts (a cell can cross a cup's cavity and
cut both walls); every part is a fragment.

``margin`` > 0 shifts the bisector sheets by ±margin/2, leaving a gap of ``margin`` between
neighbours. ``recursion`` re-fractures the largest ``recursion_fraction`` of the pieces.

Partial mode cuts 1-2 box-like cells (jagged walls too) centred near the rim/edge from the
body, which stays in one piece.

Surface labels come from manifold3d's originalID bookkeeping: every output triangle remembers
which input solid it came from, so a face is intact iff it came from the original object.

Fragment filter (the paper's "larger than 2 cm in their smallest dimension" and "thickness less
than 0.5 mm are excluded"): a glass shard's thinnest oriented-bounding-box extent *is* its wall
thickness, so the 2 cm rule is applied to the smallest in-plane extent -- the second-smallest OBB
extent must be >= ``min_dimension`` -- and the thickness rule to the smallest OBB extent
(>= ``min_thickness``). For a curved shard the smallest OBB extent also contains the curvature's
sagitta, so it over-estimates the glass thickness; the thickness rule is therefore lenient there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import manifold3d
import numpy as np
import trimesh

from datagen.geometry.cutters import Bisector, halfspace, make_bisector
from datagen.geometry.labels import classify_shape, obb_extents
from datagen.geometry.meshio import mesh_arrays_with_origin, to_manifold, to_trimesh_with_origin
from datagen.geometry.objects import ParametricObject

_MODES = ("complete", "partial")
_SLIVER_VOLUME = 1e-9  # fraction of (object size)^3 below which a piece is numerical debris


@dataclass
class FractureConfig:
    """Fracture parameters; lengths in metres. See the module docstring for the semantics."""

    seed_count: tuple[int, int] = (6, 12)
    seed_noise: float = 0.02
    margin: float = 0.0
    recursion: int = 0
    recursion_fraction: float = 0.25
    jagged_amplitude: float = 0.001
    jagged_resolution: float = 0.003
    mode: str = "complete"
    partial_pieces: tuple[int, int] = (1, 2)
    min_dimension: float = 0.02
    min_thickness: float = 0.0005
    # Seeds on a thin wall are moved into the wall and jittered along it, so that the cuts run across
    # the wall: a crack in a plate or shell is driven by in-plane tension and crosses
    # the thickness near square to the surface (slanted by bending by some degrees, not tens). Jittered
    # in 3D, a surface seed lands above or below the wall and the bisectors lean: the pipeline's
    # seed_noise 0.15 gave demo panes faces 45-65 deg off square, which a vertical gel cannot image.
    # Off by default so that seeded geometry made without it stays the same (tests/geometry pins it).
    seeds_mid_wall: bool = False

    def validate(self) -> None:
        """Raise a one-line ValueError naming the first bad field."""
        _check_int_range("fracture.seed_count", self.seed_count, 2)
        _check_int_range("fracture.partial_pieces", self.partial_pieces, 1)
        for name in ("seed_noise", "margin", "jagged_amplitude", "min_dimension", "min_thickness"):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f"fracture.{name}: must be a finite number >= 0, got {value!r}")
        if not (math.isfinite(self.jagged_resolution) and self.jagged_resolution > 0.0):
            raise ValueError(f"fracture.jagged_resolution: must be > 0, got {self.jagged_resolution!r}")
        if int(self.recursion) != self.recursion or self.recursion < 0:
            raise ValueError(f"fracture.recursion: must be an integer >= 0, got {self.recursion!r}")
        if not 0.0 < self.recursion_fraction <= 1.0:
            raise ValueError(f"fracture.recursion_fraction: must be in (0, 1], got {self.recursion_fraction!r}")
        if self.mode not in _MODES:
            raise ValueError(f"fracture.mode: expected one of {_MODES}, got {self.mode!r}")


def _check_int_range(where: str, value: tuple[int, int], minimum: int) -> None:
    try:
        lo, hi = value
    except (TypeError, ValueError):
        raise ValueError(f"{where}: expected [min, max], got {value!r}") from None
    if int(lo) != lo or int(hi) != hi:
        raise ValueError(f"{where}: expected integers, got [{lo}, {hi}]")
    if lo > hi:
        raise ValueError(f"{where}: min {lo} > max {hi}")
    if lo < minimum:
        raise ValueError(f"{where}: min {lo} < {minimum}")


@dataclass
class Fragment:
    """One piece, stored in a local frame (origin at its centroid, axes = principal axes)."""

    index: int
    mesh: trimesh.Trimesh
    to_parent: np.ndarray  # 4x4 rigid transform, local -> intact object frame
    fractured_faces: np.ndarray  # bool per face: True = created by fracture
    shape_class: str
    is_body: bool
    volume: float
    extents: np.ndarray = field(default_factory=lambda: np.zeros(3))  # sorted OBB extents


@dataclass
class FractureResult:
    """Kept fragments (partial mode: body first), dropped (pre-filter index, reason), the mode,
    and the drawn seed count (partial mode: the number of pieces asked to detach). `recursion`
    applies to complete mode only."""

    fragments: list[Fragment]
    dropped: list[tuple[int, str]]
    mode: str
    seed_count: int


# --------------------------------------------------------------------------- sampling


def sample_surface(mesh: trimesh.Trimesh, count: int, rng: np.random.Generator) -> np.ndarray:
    """Area-weighted uniform points on a mesh surface, drawn from the given generator."""
    return _sample_surface_faces(mesh, count, rng)[0]


def _sample_surface_faces(mesh: trimesh.Trimesh, count: int, rng: np.random.Generator
                          ) -> tuple[np.ndarray, np.ndarray]:
    """``sample_surface``'s points and the face each lies on (the same draws from ``rng``)."""
    area = mesh.area_faces
    faces = rng.choice(len(area), size=count, p=area / area.sum())
    r1, r2 = rng.random(count), rng.random(count)
    s = np.sqrt(r1)
    tri = mesh.triangles[faces]
    pts = (1.0 - s)[:, None] * tri[:, 0] + (s * (1.0 - r2))[:, None] * tri[:, 1] + (s * r2)[:, None] * tri[:, 2]
    return pts, faces


# A surface point counts as on a thin wall when the wall behind it (along the inward normal) is at
# most this share of the object's size: a pane's rim faces and a solid knob are not walls.
_WALL_MAX_SHARE = 0.2


def _wall_depth(mesh: trimesh.Trimesh, origins: np.ndarray, inward: np.ndarray) -> np.ndarray:
    """Distance from each surface point along its inward normal to where the ray leaves the solid
    (inf where it does not)."""
    eps = 1e-6 * _size(mesh)
    starts = origins + eps * inward
    locs, ray_idx, _ = mesh.ray.intersects_location(starts, inward, multiple_hits=False)
    depth = np.full(len(origins), np.inf)
    if len(ray_idx):
        depth[ray_idx] = np.linalg.norm(locs - starts[ray_idx], axis=1) + eps
    return depth


def _size(mesh: trimesh.Trimesh) -> float:
    return float(np.ptp(mesh.bounds, axis=0).max())


def _draw_seeds(solid: manifold3d.Manifold, count: int, noise: float, rng: np.random.Generator,
                mid_wall: bool = False) -> np.ndarray:
    mesh, _ = to_trimesh_with_origin(solid)
    size = _size(mesh)
    pts, faces = _sample_surface_faces(mesh, count, rng)
    jitter = rng.normal(0.0, noise * size, pts.shape)
    if mid_wall:  # FractureConfig.seeds_mid_wall: same draws, the seed put in the wall and moved along it
        normal = np.asarray(mesh.face_normals)[faces]
        depth = _wall_depth(mesh, pts, -normal)
        wall = depth <= _WALL_MAX_SHARE * size
        across = (jitter * normal).sum(axis=1, keepdims=True)
        # Across the wall the seed stays inside it: tanh of the jitter's normal part (in units of its
        # spread) places it between the faces, so neighbouring cuts lean by up to ~atan(t / spacing)
        # (a 5.6 mm pane cut every 30 mm: 0-11 deg), as bending tilts real cuts.
        inside = 0.5 * np.where(wall, depth, 0.0)[:, None] * (np.tanh(across / max(noise * size, 1e-12)) - 1.0)
        pts = np.where(wall[:, None], pts + inside * normal, pts)
        jitter = np.where(wall[:, None], jitter - across * normal, jitter)
    pts = pts + jitter
    # Coincident seeds have no bisector; nudging is deterministic and never needed in practice.
    for i in range(1, len(pts)):
        while np.min(np.linalg.norm(pts[:i] - pts[i], axis=1)) < 1e-6:
            pts[i] = pts[i] + 1e-5
    return pts


# --------------------------------------------------------------------------- cutting


def _bounds(solid: manifold3d.Manifold) -> tuple[np.ndarray, np.ndarray]:
    b = np.asarray(solid.bounding_box(), dtype=np.float64)
    return b[:3], b[3:]


def _polytope(walls: list[Bisector], lo: np.ndarray, hi: np.ndarray, slack: float) -> manifold3d.Manifold:
    """Planar cell (every plane pushed outwards by `slack`) clipped to the box [lo, hi].

    Each jagged sheet stays within its amplitude of its plane, so this convex polytope contains
    the jagged cell. It is cheap (plane trims of a box) and tight, which keeps the jagged
    booleans small.
    """
    box = manifold3d.Manifold.cube((hi - lo).tolist(), False).translate(lo.tolist())
    for wall in walls:
        # trim_by_plane keeps the +normal side; the cell is on the -normal side of each wall.
        box = box.trim_by_plane((-wall.normal).tolist(), float(-(wall.point @ wall.normal) - slack))
        if box.is_empty():
            break
    return box


def _cell(walls: list[Bisector], hull: manifold3d.Manifold, offset: float) -> manifold3d.Manifold:
    """Jagged cell within `hull`: the hull cut by every wall's sheet (moved by `offset`).

    Each sheet's grid is laid over the footprint of the cell cut so far, so the wall order and
    every intermediate cell fix the geometry; seeded datasets depend on it
    (tests/geometry/test_geometry_fracture_pinned.py).
    """
    cell = hull
    verts = tris = None  # the cell's mesh, fetched again only after a cut changed it
    for wall in walls:
        if verts is None:
            if cell.is_empty():
                break
            mesh = cell.to_mesh64()
            verts, tris = mesh.vert_properties[:, :3], mesh.tri_verts
        hs = halfspace(wall, verts, offset, tris)
        if isinstance(hs, str):
            if hs == "none":
                return manifold3d.Manifold()
            continue
        cell = cell ^ hs
        verts = None
    return cell


def _carve(
    remainder: manifold3d.Manifold, walls: list[Bisector], margin: float
) -> tuple[manifold3d.Manifold, manifold3d.Manifold]:
    """Split `remainder` into (cell piece, rest) along `walls`, leaving a `margin` gap.

    The cell solid is built first and then both intersected with and subtracted from the
    remainder. (Subtracting the piece itself instead would subtract surfaces coincident with the
    remainder's own, which leaves zero-volume slivers.) The cell only has to be right inside the
    remainder's (padded) bounds: outside them it never meets material.
    """
    lo, hi = _bounds(remainder)
    pad = 1e-3 * float((hi - lo).max()) + 1e-5  # keep box faces off the material's own faces
    slack = 1.01 * max((w.amplitude for w in walls), default=0.0) + 0.5 * margin + 1e-6
    hull = _polytope(walls, lo - pad, hi + pad, slack)
    if hull.is_empty():
        return manifold3d.Manifold(), remainder
    inner = _cell(walls, hull, -0.5 * margin)
    if margin <= 0.0:
        return remainder.split(inner)  # one boolean for both sides of the same cutter
    return remainder ^ inner, remainder - _cell(walls, hull, 0.5 * margin)


def _voronoi(
    solid: manifold3d.Manifold, seeds: np.ndarray, cfg: FractureConfig, size: float, rng: np.random.Generator
) -> list[manifold3d.Manifold]:
    """Sequential Voronoi partition of `solid` (see module docstring); connected parts."""
    pieces: list[manifold3d.Manifold] = []
    remainder = solid
    n = len(seeds)
    for k in range(n - 1):
        if remainder.is_empty():
            break
        walls = [
            make_bisector(seeds[k], seeds[j], cfg.jagged_amplitude, cfg.jagged_resolution, size, rng)
            for j in range(k + 1, n)
        ]
        piece, remainder = _carve(remainder, walls, cfg.margin)
        pieces.extend(piece.decompose() if not piece.is_empty() else [])
    if not remainder.is_empty():
        pieces.extend(remainder.decompose())
    return [p for p in pieces if p.volume() > 0.0]


def _draw_count(bounds: tuple[int, int], rng: np.random.Generator) -> int:
    return int(rng.integers(int(bounds[0]), int(bounds[1]) + 1))


def _complete(
    solid: manifold3d.Manifold, cfg: FractureConfig, size: float, rng: np.random.Generator
) -> tuple[list[manifold3d.Manifold], int]:
    count = _draw_count(cfg.seed_count, rng)
    pieces = _voronoi(solid, _draw_seeds(solid, count, cfg.seed_noise, rng, cfg.seeds_mid_wall), cfg, size, rng)
    for _ in range(int(cfg.recursion)):
        order = sorted(range(len(pieces)), key=lambda i: -pieces[i].volume())
        n_big = max(1, round(cfg.recursion_fraction * len(pieces)))
        big = set(order[:n_big])
        refined: list[manifold3d.Manifold] = []
        for i, piece in enumerate(pieces):
            if i not in big:
                refined.append(piece)
                continue
            sub = _draw_count(cfg.seed_count, rng)
            seeds = _draw_seeds(piece, sub, cfg.seed_noise, rng, cfg.seeds_mid_wall)
            refined.extend(_voronoi(piece, seeds, cfg, size, rng))
        pieces = refined
    return pieces, count


# --------------------------------------------------------------------------- partial mode


def _edge_candidates(mesh: trimesh.Trimesh, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Surface points in the rim/edge band and the inward direction to push a cell centre.

    Tall objects (cups, bottles) break at the rim: the top 10 % of the height. Flat ones
    (panes, dishes, lids) break at the outer edge: the outer 10 % of the radial extent.
    """
    pts = sample_surface(mesh, 2000, rng)
    lo, hi = mesh.bounds
    height = hi[2] - lo[2]
    centre_xy = 0.5 * (lo[:2] + hi[:2])
    radial = np.linalg.norm(pts[:, :2] - centre_xy, axis=1)
    if height >= 0.5 * np.ptp(mesh.bounds[:, :2], axis=0).max():
        band = pts[pts[:, 2] >= hi[2] - 0.1 * height]
        inward = np.tile([0.0, 0.0, -1.0], (len(band), 1))
    else:
        band = pts[radial >= 0.9 * radial.max()]
        d = np.column_stack([centre_xy - band[:, :2], np.zeros(len(band))])
        inward = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    return band, inward


def _partial(
    solid: manifold3d.Manifold, cfg: FractureConfig, size: float, rng: np.random.Generator
) -> tuple[list[manifold3d.Manifold], int]:
    """Body first, then the detached pieces."""
    mesh, _ = to_trimesh_with_origin(solid)
    band, inward = _edge_candidates(mesh, rng)
    count = _draw_count(cfg.partial_pieces, rng)
    body = solid
    detached: list[manifold3d.Manifold] = []
    for _ in range(count):
        best: tuple[manifold3d.Manifold, manifold3d.Manifold] | None = None
        for _attempt in range(8):
            k = int(rng.integers(len(band)))
            cell = float(rng.uniform(0.3, 0.55)) * size
            cell = max(cell, min(2.5 * cfg.min_dimension, size))
            centre = band[k] + 0.25 * cell * inward[k]
            rot = _random_rotation(rng)
            neighbours = [
                centre + s * float(rng.uniform(0.85, 1.15)) * cell * rot[:, a] for a in range(3) for s in (1, -1)
            ]
            walls = [
                make_bisector(centre, nb, cfg.jagged_amplitude, cfg.jagged_resolution, size, rng)
                for nb in neighbours
            ]
            piece, rest = _carve(body, walls, cfg.margin)
            if piece.is_empty():
                continue
            best = (piece, rest)
            # Accept only clean breaks: one detached piece and a body still in one part.
            if len(piece.decompose()) == 1 and len(rest.decompose()) == 1:
                break
        if best is None:
            continue
        piece, rest = best
        parts = sorted(rest.decompose(), key=lambda p: -p.volume())
        body = parts[0]
        detached.extend(parts[1:])
        detached.extend(piece.decompose())
    return [body, *detached], count


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


# --------------------------------------------------------------------------- fragments


def _local_frame(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """4x4 local->parent transform: origin at the centroid, axes along principal inertia axes.

    The mass properties and principal axes are trimesh's (``center_mass``,
    ``principal_inertia_vectors``: the same functions on the same triangles), taken without
    building a Trimesh for the parent-frame mesh.
    """
    tri = vertices[faces]
    props = trimesh.triangles.mass_properties(triangles=tri, crosses=trimesh.triangles.cross(tri), density=None,
                                              center_mass=None, skip_inertia=False)
    c = np.asarray(props.center_mass, dtype=np.float64)
    _, vectors = trimesh.inertia.principal_axis(props.inertia)
    axes = np.array(vectors, dtype=np.float64).T  # columns
    if not np.all(np.isfinite(axes)) or abs(abs(np.linalg.det(axes)) - 1.0) > 1e-6:
        axes = np.eye(3)
    if np.linalg.det(axes) < 0:
        axes[:, 2] = -axes[:, 2]
    tf = np.eye(4)
    tf[:3, :3] = axes
    tf[:3, 3] = c
    return tf


def _make_fragment(
    index: int, solid: manifold3d.Manifold, object_id: int, is_body: bool
) -> Fragment:
    vertices, faces, origin = mesh_arrays_with_origin(solid)
    fractured = origin != object_id
    to_parent = _local_frame(vertices, faces)
    rot, t = to_parent[:3, :3], to_parent[:3, 3]
    local = trimesh.Trimesh(vertices=(vertices - t) @ rot, faces=faces, process=False)
    return Fragment(
        index=index,
        mesh=local,
        to_parent=to_parent,
        fractured_faces=fractured,
        shape_class=classify_shape(local, ~fractured),
        is_body=is_body,
        volume=float(local.volume),
        extents=obb_extents(local),
    )


def _reject_reason(frag: Fragment, cfg: FractureConfig) -> str | None:
    thickness, in_plane = frag.extents[0], frag.extents[1]
    if in_plane < cfg.min_dimension:
        return f"smallest in-plane extent {in_plane * 1000:.1f} mm < min_dimension {cfg.min_dimension * 1000:.1f} mm"
    if thickness < cfg.min_thickness:
        return f"thickness {thickness * 1000:.2f} mm < min_thickness {cfg.min_thickness * 1000:.2f} mm"
    return None


def fracture_object(obj: ParametricObject, cfg: FractureConfig, rng: np.random.Generator) -> FractureResult:
    """Break `obj` into fragments per `cfg` (see module docstring); all randomness from `rng`."""
    cfg.validate()
    solid = to_manifold(obj.mesh).as_original()
    object_id = solid.original_id()
    size = _size(obj.mesh)
    if cfg.mode == "complete":
        pieces, count = _complete(solid, cfg, size, rng)
        body_index = -1
    else:
        pieces, count = _partial(solid, cfg, size, rng)
        body_index = 0
    fragments: list[Fragment] = []
    dropped: list[tuple[int, str]] = []
    sliver = _SLIVER_VOLUME * size**3
    for i, piece in enumerate(pieces):
        if i != body_index and piece.volume() < sliver:
            # Numerical crumbs where cells graze a corner: nothing a gripper or camera sees.
            dropped.append((i, f"degenerate sliver (volume {piece.volume():.3g} m^3)"))
            continue
        frag = _make_fragment(i, piece, object_id, is_body=i == body_index)
        reason = None if frag.is_body else _reject_reason(frag, cfg)
        if reason is None:
            fragments.append(frag)
        else:
            dropped.append((i, reason))
    return FractureResult(fragments=fragments, dropped=dropped, mode=cfg.mode, seed_count=count)
