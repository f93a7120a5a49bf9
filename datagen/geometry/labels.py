"""Fragment shape classes (planar / curved / irregular) and size measures, per the paper.

Paper rule (Sec. III-A): a fragment is *Planar* if at least 70 % of its surface area fits a plane
within 1 mm; otherwise *Curved* if its intact facets show a consistent cylindrical or spherical
curvature within a fitting-error tolerance; otherwise *Irregular*.

Interpretation used here, because a glass shard is a thin slab with two faces:

* Planar: the shard has two sheets (front/back, told apart by the sign of their normal along
  the dominant normal direction); each sheet gets its own least-squares plane and a face
  "fits" if all its vertices are within `planar_tol` of its sheet's plane. The fraction is
  measured over the *intact* area by default (``area_basis="intact"``): for 3-6 mm glass and
  2 cm shards the cut faces alone can exceed 30 % of the area, which would make even a window
  shard non-planar. ``area_basis="total"`` gives the paper's literal reading.
* Curved: intact faces are split into smooth sheets (neighbouring faces meeting at less than
  `sheet_angle_deg`). Every sheet holding at least `min_sheet_fraction` of the intact area must
  fit a cylinder or sphere with RMSE <= `curved_rmse` (default 0.5 mm: about 1/6 of a typical
  wall thickness, well above the 0.1 mm facetting error of 48-segment revolved meshes and well
  below what fitting a cylinder across a wall/bottom corner gives) and fit it clearly better
  than a plane. Cylinder sheets must share an axis direction (within 20 degrees): that is the
  "consistent curvature". A flat sheet next to a curved one (wall + bottom) means multiple
  curvature modes, hence Irregular.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.optimize import leastsq
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull, QhullError

PLANAR = "planar"
CURVED = "curved"
IRREGULAR = "irregular"
SHAPE_CLASSES: tuple[str, ...] = (PLANAR, CURVED, IRREGULAR)

DEFAULT_CURVED_RMSE = 0.0005  # metres, see module docstring
_MAX_CURVED_RADIUS = 1.0  # metres; flatter than this is treated as a plane
_MAX_AXIS_ANGLE_DEG = 20.0
_MAX_FIT_POINTS = 300
# trimesh.convex.QHULL_DEFAULT, and the digits its merge_vertices rounds to (tol.merge 1e-8).
_QHULL_OPTIONS = "Qt QbB Pp"
_MERGE_DIGITS = 8
# Directions whose box is searched before the lower bounds prune the rest (obb_extents).
_OBB_FIRST = 8


def obb_extents(mesh: trimesh.Trimesh) -> np.ndarray:
    """Extents of the minimum-volume oriented bounding box, sorted ascending (metres).

    The box is trimesh's (``trimesh.bounds.oriented_bounds``: candidate directions are the
    convex hull's face normals, merged to 0.1 rad; per direction the minimum-area rectangle of
    the hull's silhouette). Its per-direction Python loop was most of the fragment time, so the
    search runs batched over all directions here (`_obb_extents_batched`) and picks the same
    direction; the hull is built from qhull directly (`_hull_arrays`), the same hull trimesh
    builds without its Trimesh bookkeeping. Any case these do not handle goes through trimesh.

    Falls back to the principal-axes box when trimesh's exact search fails (it can on
    near-degenerate hulls of slivers).
    """
    try:
        fast = _obb_extents_batched(mesh)
        if fast is not None:
            return fast
        _, extents = trimesh.bounds.oriented_bounds(mesh)
        return np.sort(np.asarray(extents, dtype=np.float64))
    except (TypeError, ValueError, IndexError, np.linalg.LinAlgError):
        pts = np.asarray(mesh.vertices, dtype=np.float64)
        centred = pts - pts.mean(axis=0)
        _, _, vt = np.linalg.svd(centred, full_matrices=False)
        return np.sort(np.ptp(centred @ vt.T, axis=0))


def _obb_extents_batched(mesh: trimesh.Trimesh) -> np.ndarray | None:
    """trimesh's oriented-bounds search with all candidate directions at once; None where the
    batch does not apply (degenerate hull, a direction without silhouette): trimesh decides."""
    arrays = _hull_arrays(np.asarray(mesh.vertices, dtype=np.float64))
    closed_hull = arrays is not None  # checked closed and consistently wound: the bounds below hold
    if arrays is None:
        try:
            hull = mesh.convex_hull
        except Exception:  # qhull failure (flat input): trimesh has its own coplanar path
            return None
        arrays = (np.asarray(hull.vertices, dtype=np.float64), np.asarray(hull.face_adjacency),
                  np.asarray(hull.face_adjacency_edges), np.asarray(hull.face_normals),
                  np.asarray(hull.area_faces))
    vertices, adj, edge, hull_normals, hull_area = arrays
    if len(adj) == 0 or len(vertices) < 4:
        return None
    sph = trimesh.util.vector_to_spherical(trimesh.util.vector_hemisphere(hull_normals))
    sph = sph[trimesh.grouping.unique_rows(sph, digits=1)[0]]
    normals = trimesh.util.spherical_to_vector(sph)
    dots = hull_normals @ normals.T  # (F, C)
    visible = dots.T > -1e-10  # (C, F)
    live = visible.any(axis=1)
    if not live.any():
        return None
    silhouette = visible[:, adj[:, 0]] ^ visible[:, adj[:, 1]]  # (C, A): exactly one face visible
    projected = np.matmul(_to_plane(sph), vertices.T)  # (C, 3, N)
    cand, which = np.nonzero(silhouette)
    counts = np.bincount(cand, minlength=len(sph))
    if np.any(counts[live] == 0):
        return None
    p0 = projected[cand[:, None], np.arange(2)[None, :], edge[which, 0][:, None]]  # (M, 2)
    p1 = projected[cand[:, None], np.arange(2)[None, :], edge[which, 1][:, None]]
    vec = p1 - p0
    length = np.sqrt(np.dot(vec**2, [1, 1]))
    good = length > 1e-10
    n_good = np.bincount(cand[good], minlength=len(sph))
    if np.any(n_good[live] == 0):
        return None
    height = np.ptp(projected[:, 2, :], axis=1)
    # Only the smallest box matters, so the O(W^2) box search runs first on the directions with the
    # smallest lower bounds on their volume, then on every direction whose bound does not exceed
    # the best volume found: no other direction can win or tie.
    if closed_hull:
        lower = _box_volume_bounds(cand, edge[which], p0, p1, dots, hull_area, height, len(vertices))
    else:  # trimesh's hull, possibly open where it dropped faces: search every direction
        lower = np.zeros(len(sph))
    order = np.flatnonzero(live)[np.argsort(lower[live], kind="stable")]
    volume = np.full(len(sph), np.inf)
    head, rest = order[:_OBB_FIRST], order[_OBB_FIRST:]
    volume[head] = _box_volumes(head, cand, good, p0, vec, length, height)
    rest = rest[lower[rest] <= volume[head].min()]
    if len(rest):
        volume[rest] = _box_volumes(rest, cand, good, p0, vec, length, height)
    best = int(np.argmin(volume))  # first minimum, as trimesh's loop keeps the first
    # The chosen direction's box, computed the way trimesh does it.
    to_2d = trimesh.transformations.spherical_matrix(*sph[best]).T
    ones = np.column_stack((vertices, np.ones(len(vertices)))).T
    flat = np.dot(to_2d, ones).T[:, :3]
    _, box = trimesh.bounds.oriented_bounds_2D(flat[:, :2])
    return np.sort(np.append(box, np.ptp(flat[:, 2])))


def _box_volume_bounds(cand: np.ndarray, edges: np.ndarray, p0: np.ndarray, p1: np.ndarray, dots: np.ndarray,
                       face_area: np.ndarray, height: np.ndarray, n_vertices: int) -> np.ndarray:
    """Per direction a lower bound on the box volume `_box_volumes` gives (0 where none is known).

    That box holds the point set S = the first (smaller) vertex of every silhouette edge, so its
    base is at least the area of S's hull. The silhouette is a closed loop around the projected
    hull (area: half the hull's area weighted by |n.d|); S drops exactly the loop vertices whose
    index exceeds both neighbours' (no two of them adjacent), and dropping a vertex from the loop
    takes away the triangle it makes with its neighbours. Directions whose silhouette is not a
    simple loop (a vertex not on exactly two silhouette edges) get no bound.
    """
    n_cand = len(height)
    key_a = cand * n_vertices + edges[:, 0]
    key_b = cand * n_vertices + edges[:, 1]
    keys, degree = np.unique(np.concatenate([key_a, key_b]), return_counts=True)
    bad = np.zeros(n_cand, dtype=bool)
    bad[keys[degree != 2] // n_vertices] = True
    dropped = np.flatnonzero(~np.isin(key_b, key_a) & ~bad[cand])
    dropped = dropped[np.argsort(key_b[dropped], kind="stable")]
    first, second = dropped[0::2], dropped[1::2]
    if len(first) != len(second) or not np.array_equal(key_b[first], key_b[second]):
        return np.zeros(n_cand)
    apex = p1[first]
    u, w = p0[first] - apex, p0[second] - apex
    cut = np.bincount(cand[first], weights=0.5 * np.abs(u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0]), minlength=n_cand)
    silhouette = 0.5 * (np.abs(dots).T @ face_area)
    # Slack for rounding and for faces within the visibility threshold (|n.d| <= 1e-10).
    base = silhouette - cut - 1e-9 * face_area.sum()
    lower = np.maximum(base, 0.0) * height * (1.0 - 1e-6)
    lower[bad] = 0.0
    return lower


def _box_volumes(sub: np.ndarray, cand: np.ndarray, good: np.ndarray, p0: np.ndarray, vec: np.ndarray,
                 length: np.ndarray, height: np.ndarray) -> np.ndarray:
    """trimesh's box volume for the candidate directions `sub`: the smallest rectangle with a side
    along a silhouette edge around the first vertex of every silhouette edge, times the height."""
    asked = sub
    sub = np.sort(sub)  # rows in candidate order, as np.nonzero lists the silhouette edges
    member = np.zeros(len(height), dtype=bool)
    member[sub] = True
    row = np.full(len(height), -1)
    row[sub] = np.arange(len(sub))
    take = member[cand]
    c_row, q0 = row[cand[take]], p0[take]
    counts = np.bincount(c_row, minlength=len(sub))
    # Pad every direction's silhouette to the longest by repeating its first point and first
    # non-degenerate edge: repeats change no minimum or maximum, so no masks are needed.
    first = np.cumsum(counts) - counts
    slot = np.arange(len(c_row)) - np.repeat(first, counts)
    width = int(counts.max())
    pts = np.repeat(q0[np.minimum(first, len(c_row) - 1)][:, None, :], width, axis=1)
    pts[c_row, slot] = q0
    gtake = take & good
    g_row = row[cand[gtake]]
    n_good = np.bincount(g_row, minlength=len(sub))
    gfirst = np.cumsum(n_good) - n_good
    gslot = np.arange(len(g_row)) - np.repeat(gfirst, n_good)
    unit = vec[gtake] / length[gtake, None]
    dirs = np.repeat(unit[np.minimum(gfirst, len(g_row) - 1)][:, None, :], width, axis=1)
    dirs[g_row, gslot] = unit
    axes = np.concatenate([dirs, np.stack([-dirs[..., 1], dirs[..., 0]], axis=-1)], axis=1)  # edge, perp
    proj = np.matmul(axes, np.swapaxes(pts, 1, 2))  # (S, 2W, W): every point on every axis
    span = proj.max(axis=2) - proj.min(axis=2)
    area = (span[:, :width] * span[:, width:]).min(axis=1)
    return (area * height[sub])[np.searchsorted(sub, asked)]


def _hull_arrays(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """The convex hull trimesh's ``mesh.convex_hull`` gives -- vertices, face adjacency, the
    adjacent faces' shared (sorted) edges, outward unit face normals, face areas -- from qhull
    directly.

    Building the hull Trimesh (vertex merging, winding repair, cached adjacency) was about half
    of ``obb_extents``. The same qhull call and the same steps are done here on plain arrays, so
    the vertices, faces and normals are trimesh's; None wherever trimesh would do more than
    these steps (a qhull retry, vertices it would merge, a winding it would repair), and the
    caller asks trimesh.
    """
    try:
        hull = ConvexHull(points, qhull_options=_QHULL_OPTIONS)
    except QhullError:
        return None
    vid = np.sort(hull.vertices)
    remap = np.zeros(len(hull.points), dtype=np.int64)
    remap[vid] = np.arange(len(vid))
    faces = remap[hull.simplices]
    vertices = hull.points[vid]
    n_v = len(vertices)
    if n_v < 4:
        return None
    scaled = (vertices * 10.0**_MERGE_DIGITS).round().astype(np.int64)
    rows = scaled[np.lexsort(scaled.T)]
    if np.any(np.all(rows[1:] == rows[:-1], axis=1)):
        return None  # trimesh's merge_vertices would change the hull
    tri = vertices[faces]
    crosses = trimesh.triangles.cross(tri)
    normals, valid = trimesh.util.unitize(crosses, check_valid=True)
    faces, crosses, tri = faces[valid], crosses[valid], tri[valid]
    area = trimesh.triangles.area(crosses=crosses)
    centre = tri.mean(axis=1)
    if not area.sum() > 0.0:
        return None
    centroid = np.average(centre, weights=area, axis=0)
    backwards = ((centre - centroid) * normals).sum(axis=1) < 0.0
    faces[backwards] = faces[backwards][:, ::-1]
    normals[backwards] *= -1.0
    # Adjacency from directed edges: with outward winding every edge (a, b) of one face is (b, a)
    # of exactly one other; anything else is a winding trimesh would repair.
    directed = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    owner = np.repeat(np.arange(len(faces)), 3)
    key = directed[:, 0] * n_v + directed[:, 1]
    order = np.argsort(key)
    sorted_key = key[order]
    if len(sorted_key) > 1 and np.any(sorted_key[1:] == sorted_key[:-1]):
        return None
    reverse = directed[:, 1] * n_v + directed[:, 0]
    pos = np.minimum(np.searchsorted(sorted_key, reverse), len(key) - 1)
    if not np.array_equal(sorted_key[pos], reverse):
        return None
    mate = owner[order[pos]]
    once = directed[:, 0] < directed[:, 1]
    adj = np.sort(np.column_stack([owner[once], mate[once]]), axis=1)
    edge = np.sort(directed[once], axis=1)
    # trimesh would invert a hull whose signed volume came out negative.
    out = vertices[faces]
    if np.einsum("ij,ij->", out[:, 0], np.cross(out[:, 1], out[:, 2])) <= 0.0:
        return None
    return vertices, adj, edge, normals, area


def _to_plane(sph: np.ndarray) -> np.ndarray:
    """(C, 3, 3) rotations taking each spherical direction (theta, phi) to +z: the transposed
    rotation part of trimesh's ``spherical_matrix`` (Euler 'sxyz' with angles 0, phi, theta)."""
    st, ct = np.sin(sph[:, 0]), np.cos(sph[:, 0])
    sp, cp = np.sin(sph[:, 1]), np.cos(sph[:, 1])
    m = np.empty((len(sph), 3, 3))
    m[:, 0, 0], m[:, 0, 1], m[:, 0, 2] = cp * ct, cp * st, -sp
    m[:, 1, 0], m[:, 1, 1], m[:, 1, 2] = -st, ct, 0.0
    m[:, 2, 0], m[:, 2, 1], m[:, 2, 2] = sp * ct, sp * st, cp
    return m


# --------------------------------------------------------------------------- primitive fits


def fit_plane(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Least-squares plane: (centroid, unit normal, RMSE of point-plane distances)."""
    pts = np.asarray(points, dtype=np.float64)
    c = pts.mean(axis=0)
    _, _, vt = np.linalg.svd(pts - c, full_matrices=False)
    n = vt[-1]
    rmse = float(np.sqrt(np.mean(((pts - c) @ n) ** 2)))
    return c, n, rmse


def _levenberg_marquardt(resid: Callable[[np.ndarray], np.ndarray], jac: Callable[[np.ndarray], np.ndarray],
                         x0: np.ndarray, max_nfev: int) -> tuple[np.ndarray, np.ndarray]:
    """MINPACK's lmder as ``least_squares(method="lm", max_nfev=...)`` runs it -- tolerances 1e-8,
    factor 100, Jacobian scaling -- through ``leastsq``: the same iterations and solution, without
    least_squares' per-call setup (about half of each fit). Returns (x, residuals at x)."""
    x0 = np.asarray(x0, dtype=np.float64)
    f0 = resid(x0)
    # least_squares' own checks, so that fit_sheet's ValueError handling sees the same cases.
    if not np.all(np.isfinite(f0)):
        raise ValueError("Residuals are not finite in the initial point.")
    if f0.size < x0.size:
        raise ValueError("Method 'lm' doesn't work when the number of residuals is less than the number of variables.")
    x, _, info, _, _ = leastsq(resid, x0, Dfun=jac, full_output=True, col_deriv=False, ftol=1e-8, xtol=1e-8,
                               gtol=1e-8, maxfev=max_nfev, factor=100.0, diag=None)
    return x, info["fvec"]


def fit_sphere(points: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Algebraic least-squares sphere refined geometrically: (centre, radius, RMSE)."""
    pts = np.asarray(points, dtype=np.float64)
    # |p|^2 = 2 c.p + (r^2 - |c|^2) is linear in (c, k).
    a = np.column_stack([2.0 * pts, np.ones(len(pts))])
    sol, *_ = np.linalg.lstsq(a, (pts**2).sum(axis=1), rcond=None)
    c0 = sol[:3]
    r0 = float(np.sqrt(max(sol[3] + c0 @ c0, 0.0)))

    def resid(x: np.ndarray) -> np.ndarray:
        return np.linalg.norm(pts - x[:3], axis=1) - x[3]

    def jac(x: np.ndarray) -> np.ndarray:
        d = pts - x[:3]
        dist = np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
        return np.hstack([-d / dist, -np.ones((len(pts), 1))])

    x, fun = _levenberg_marquardt(resid, jac, np.append(c0, r0), 100)
    rmse = float(np.sqrt(np.mean(fun**2)))
    return x[:3], float(abs(x[3])), rmse


def _perp_basis(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(a, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(a, e1)


def fit_cylinder(
    points: np.ndarray, normals: np.ndarray, weights: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Least-squares cylinder: (point on axis, unit axis, radius, RMSE of radial residuals).

    Initial axis: surface normals of a cylinder are all perpendicular to its axis, so the axis
    is the least-spread direction of the normals. Initial centre and radius solve p = c + r n
    linearly in the cross-section plane; then all five parameters are refined.
    """
    pts = np.asarray(points, dtype=np.float64)
    nrm = np.asarray(normals, dtype=np.float64)
    w = np.ones(len(nrm)) if weights is None else np.asarray(weights, dtype=np.float64)
    evals, evecs = np.linalg.eigh((nrm * w[:, None]).T @ nrm)
    a0 = evecs[:, 0]
    e1, e2 = _perp_basis(a0)
    p2 = np.column_stack([pts @ e1, pts @ e2])
    n2 = np.column_stack([nrm @ e1, nrm @ e2])
    if len(pts) == len(nrm):
        # p_i = c + r n_i, stacked over both coordinates.
        rows = np.zeros((2 * len(pts), 3))
        rows[0::2, 0] = 1.0
        rows[1::2, 1] = 1.0
        rows[0::2, 2] = n2[:, 0]
        rows[1::2, 2] = n2[:, 1]
        sol, *_ = np.linalg.lstsq(rows, p2.reshape(-1), rcond=None)
        c2, r0 = sol[:2], abs(float(sol[2]))
    else:
        c2, r0 = p2.mean(axis=0), float(np.ptp(p2, axis=0).max())
    c0 = c2[0] * e1 + c2[1] * e2

    def unpack(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        axis = a0 + x[0] * e1 + x[1] * e2
        axis /= np.linalg.norm(axis)
        return c0 + x[2] * e1 + x[3] * e2, axis

    memo: dict[str, object] = {}

    def geometry(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t, radial vectors, radial distances) at x. MINPACK asks for the Jacobian at the point
        whose residuals it has just taken, so the two share this work."""
        key = x.tobytes()
        if memo.get("key") != key:
            c, axis = unpack(x)
            d = pts - c
            t = d @ axis
            radial = d - np.outer(t, axis)
            memo.update(key=key, value=(t, radial, np.linalg.norm(radial, axis=1)))
        return memo["value"]  # type: ignore[return-value]

    def resid(x: np.ndarray) -> np.ndarray:
        return geometry(x)[2] - x[4]

    def jac(x: np.ndarray) -> np.ndarray:
        # Analytic: with rho the radial vector (perpendicular to the axis), t = d.axis and
        # raw = a0 + x0 e1 + x1 e2, dr/dx0 = -t (rho^.e1)/|raw|, dr/dx2 = -(rho^.e1), dr/dx4 = -1
        # (finite differences cost five residual calls per step and were most of the fit).
        raw = a0 + x[0] * e1 + x[1] * e2
        t, radial, dist = geometry(x)
        unit = radial / np.maximum(dist[:, None], 1e-12)
        u1, u2 = unit @ e1, unit @ e2
        scale = -t / np.linalg.norm(raw)
        return np.column_stack([scale * u1, scale * u2, -u1, -u2, -np.ones(len(pts))])

    x0 = np.array([0.0, 0.0, 0.0, 0.0, max(r0, 1e-6)])
    x, fun = _levenberg_marquardt(resid, jac, x0, 200)
    c, axis = unpack(x)
    rmse = float(np.sqrt(np.mean(fun**2)))
    return c, axis, float(abs(x[4])), rmse


# --------------------------------------------------------------------------- surface sheets


@dataclass
class _Surface:
    """The per-face arrays the classification reads, fetched from the trimesh once.

    Every trimesh property access re-hashes the mesh to validate its cache; the classification
    reads them dozens of times per fragment. The values are trimesh's own.
    """

    faces: np.ndarray
    triangles: np.ndarray
    normals: np.ndarray
    area: np.ndarray
    mesh: trimesh.Trimesh
    _adjacency: np.ndarray | None = None

    @staticmethod
    def of(mesh: trimesh.Trimesh) -> _Surface:
        return _Surface(np.asarray(mesh.faces), np.asarray(mesh.triangles), np.asarray(mesh.face_normals),
                        np.asarray(mesh.area_faces), mesh)

    def adjacency(self) -> np.ndarray:
        """Pairs of faces sharing an edge: the pairs trimesh's ``face_adjacency`` lists (in another
        order, which nothing here depends on)."""
        if self._adjacency is None:
            self._adjacency = _edge_mates(self.faces)
            if self._adjacency is None:  # not a closed oriented manifold: trimesh's grouping decides
                self._adjacency = np.asarray(self.mesh.face_adjacency)
        return self._adjacency


def _edge_mates(faces: np.ndarray) -> np.ndarray | None:
    """Face pairs across every edge of a closed, consistently wound mesh (each directed edge
    (a, b) has exactly one reverse (b, a)); None for any other mesh."""
    if len(faces) == 0:
        return None
    n_v = int(faces.max()) + 1
    directed = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2).astype(np.int64)
    key = directed[:, 0] * n_v + directed[:, 1]
    order = np.argsort(key)
    sorted_key = key[order]
    if np.any(sorted_key[1:] == sorted_key[:-1]) or np.any(directed[:, 0] == directed[:, 1]):
        return None
    reverse = directed[:, 1] * n_v + directed[:, 0]
    pos = np.minimum(np.searchsorted(sorted_key, reverse), len(key) - 1)
    if not np.array_equal(sorted_key[pos], reverse):
        return None
    owner = np.repeat(np.arange(len(faces)), 3)
    once = directed[:, 0] < directed[:, 1]
    pairs = np.column_stack([owner[once], owner[order[pos]][once]])
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    return np.sort(pairs, axis=1)


def smooth_sheets(mesh: trimesh.Trimesh, face_mask: np.ndarray, max_angle_deg: float = 30.0) -> list[np.ndarray]:
    """Group the masked faces into smooth connected sheets (face index arrays, largest first)."""
    return _smooth_sheets(_Surface.of(mesh), face_mask, max_angle_deg)


def _smooth_sheets(surf: _Surface, face_mask: np.ndarray, max_angle_deg: float) -> list[np.ndarray]:
    mask = np.asarray(face_mask, dtype=bool)
    idx = np.flatnonzero(mask)
    if len(idx) == 0:
        return []
    adj = surf.adjacency()
    adj = adj[mask[adj[:, 0]] & mask[adj[:, 1]]]
    # trimesh's face_adjacency_angles: arccos of the clipped dot of the two unit normals.
    angles = trimesh.geometry.vector_angle(surf.normals[adj]) if len(adj) else np.zeros(0)
    adj = adj[angles < np.radians(max_angle_deg)]
    n = len(surf.faces)
    graph = coo_matrix((np.ones(len(adj)), (adj[:, 0], adj[:, 1])), shape=(n, n))
    _, comp = connected_components(graph, directed=False)
    # Sheets keyed by component in order of their first masked face, then sorted by area
    # (stable, so equal areas keep that order).
    labels = comp[idx]
    uniq, first = np.unique(labels, return_index=True)
    by_first = uniq[np.argsort(first)]
    order = np.argsort(labels, kind="stable")
    bounds = np.searchsorted(labels[order], by_first)
    ends = np.searchsorted(labels[order], by_first, side="right")
    sheets = [idx[order[b:e]] for b, e in zip(bounds, ends, strict=True)]
    sheet_area = [float(surf.area[g].sum()) for g in sheets]
    rank = sorted(range(len(sheets)), key=lambda i: -sheet_area[i])
    return [sheets[i] for i in rank]


def _sheet_points(surf: _Surface, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Deterministic samples of a sheet: face centroids and edge midpoints, with face normals.

    Vertices alone sit only on the sheet's boundary for long revolved facets; centroids and
    midpoints spread the samples over the patch without any random state.
    """
    tri = surf.triangles[faces]
    nrm = surf.normals[faces]
    area = surf.area[faces]
    mids = [tri.mean(axis=1), 0.5 * (tri[:, 0] + tri[:, 1]), 0.5 * (tri[:, 1] + tri[:, 2]),
            0.5 * (tri[:, 2] + tri[:, 0])]
    pts = np.vstack(mids)
    nrm4, area4 = np.vstack([nrm] * 4), np.concatenate([area] * 4)
    if len(pts) > _MAX_FIT_POINTS:
        # Even stride keeps the spread over the sheet and the fits fast.
        keep = np.linspace(0, len(pts) - 1, _MAX_FIT_POINTS).astype(np.int64)
        pts, nrm4, area4 = pts[keep], nrm4[keep], area4[keep]
    return pts, nrm4, area4


@dataclass
class SheetFit:
    """Best primitive for one smooth sheet."""

    kind: str  # "flat" | "cylinder" | "sphere" | "free"
    area: float
    rmse: float
    axis: np.ndarray | None = None


def fit_sheet(mesh: trimesh.Trimesh, faces: np.ndarray, curved_rmse: float) -> SheetFit:
    """Classify one sheet as flat, cylinder, sphere or free-form by least-squares fits."""
    return _fit_sheet(_Surface.of(mesh), faces, curved_rmse, defer_sphere=False)[0]


class _PendingSphere:
    """A sheet whose cylinder fit already makes it curved: the sphere fit, run only if the
    sphere-or-cylinder question can change the answer (see classify_shape)."""

    def __init__(self, pts: np.ndarray, cylinder: SheetFit) -> None:
        self.pts, self.cylinder = pts, cylinder

    def resolve(self) -> SheetFit:
        best = self.cylinder
        try:
            _, r_sph, sph_rmse = fit_sphere(self.pts)
            if r_sph <= _MAX_CURVED_RADIUS and sph_rmse < best.rmse:
                best = SheetFit("sphere", best.area, sph_rmse)
        except (np.linalg.LinAlgError, ValueError):
            pass
        return best


def _fit_sheet(surf: _Surface, faces: np.ndarray, curved_rmse: float, defer_sphere: bool
               ) -> tuple[SheetFit, _PendingSphere | None]:
    """fit_sheet's fit; with `defer_sphere`, a sheet the cylinder already makes curved comes back
    as that cylinder fit plus the sphere fit still to run (which can only turn it into a sphere,
    still curved)."""
    pts, nrm, w = _sheet_points(surf, faces)
    area = float(surf.area[faces].sum())
    _, _, plane_rmse = fit_plane(pts)
    if plane_rmse <= 0.1 * curved_rmse:
        # Flat to well within the tolerance: no curved model can be "clearly better".
        return SheetFit("flat", area, plane_rmse), None
    best = SheetFit("free", area, np.inf)
    if len(faces) >= 3:
        try:
            _, axis, r_cyl, cyl_rmse = fit_cylinder(pts, nrm, w)
            if r_cyl <= _MAX_CURVED_RADIUS and cyl_rmse < best.rmse:
                best = SheetFit("cylinder", area, cyl_rmse, axis)
        except (np.linalg.LinAlgError, ValueError):
            pass
        pending = _PendingSphere(pts, best)
        if defer_sphere and _is_curved(best, plane_rmse, curved_rmse):
            return best, pending
        best = pending.resolve()
    # Curved only if curvature explains the sheet clearly better than a plane does.
    if _is_curved(best, plane_rmse, curved_rmse):
        return best, None
    if plane_rmse <= curved_rmse:
        return SheetFit("flat", area, plane_rmse), None
    return SheetFit("free", area, min(plane_rmse, best.rmse)), None


def _is_curved(best: SheetFit, plane_rmse: float, curved_rmse: float) -> bool:
    return best.rmse <= curved_rmse and best.rmse < 0.5 * plane_rmse


# --------------------------------------------------------------------------- planar test


def planar_area_fraction(
    mesh: trimesh.Trimesh, tol: float = 0.001, face_mask: np.ndarray | None = None, iterations: int = 3
) -> float:
    """Fraction of the (masked) area lying within `tol` of the slab's front or back plane."""
    return _planar_area_fraction(_Surface.of(mesh), tol, face_mask, iterations)


def _planar_area_fraction(surf: _Surface, tol: float, face_mask: np.ndarray | None, iterations: int) -> float:
    mask = np.ones(len(surf.faces), bool) if face_mask is None else np.asarray(face_mask, bool)
    area = surf.area
    total = float(area[mask].sum())
    if total <= 0.0:
        return 0.0
    normals = surf.normals
    # Dominant normal direction of the slab (front and back normals are +-n, both count).
    scatter = (normals[mask] * area[mask, None]).T @ normals[mask]
    n_dom = np.linalg.eigh(scatter)[1][:, -1]
    tri = surf.triangles
    fitted = 0.0
    for sign in (1.0, -1.0):
        side = mask & (sign * (normals @ n_dom) > np.cos(np.radians(30.0)))
        inliers = side.copy()
        for _ in range(iterations):
            if inliers.sum() < 1:
                break
            pts = tri[inliers].reshape(-1, 3)
            c, n, _ = fit_plane(pts)
            dist = np.abs((tri - c) @ n).max(axis=1)
            new = side & (dist <= tol)
            if np.array_equal(new, inliers):
                break
            inliers = new
        fitted += float(area[inliers].sum())
    return fitted / total


# --------------------------------------------------------------------------- classification


def classify_shape(
    mesh: trimesh.Trimesh,
    intact_faces: np.ndarray,
    planar_tol: float = 0.001,
    planar_fraction: float = 0.7,
    curved_rmse: float = DEFAULT_CURVED_RMSE,
    min_sheet_fraction: float = 0.1,
    sheet_angle_deg: float = 30.0,
    area_basis: str = "intact",
) -> str:
    """Return "planar", "curved" or "irregular" for a fragment (see module docstring)."""
    intact = np.asarray(intact_faces, dtype=bool)
    if intact.shape != (len(mesh.faces),):
        raise ValueError(f"intact_faces: expected {len(mesh.faces)} flags, got shape {intact.shape}")
    if area_basis not in ("intact", "total"):
        raise ValueError(f"area_basis: expected 'intact' or 'total', got {area_basis!r}")
    if not intact.any():
        return IRREGULAR
    surf = _Surface.of(mesh)
    basis = intact if area_basis == "intact" else None
    if _planar_area_fraction(surf, planar_tol, basis, 3) >= planar_fraction:
        return PLANAR
    sheets = _smooth_sheets(surf, intact, sheet_angle_deg)
    intact_area = float(surf.area[intact].sum())
    fits: list[tuple[SheetFit, _PendingSphere | None]] = []
    for s in sheets:
        if surf.area[s].sum() < min_sheet_fraction * intact_area:
            continue
        fit, pending = _fit_sheet(surf, s, curved_rmse, defer_sphere=True)
        if fit.kind not in ("cylinder", "sphere"):
            return IRREGULAR  # one sheet that is not curved settles it; skip fitting the rest
        fits.append((fit, pending))
    if not fits:
        return IRREGULAR
    # A deferred sheet is a cylinder unless its sphere fit is better; that only matters for the
    # axis test below. If every axis that may take part is within the limit of every other, any
    # subset passes and no sphere fit is needed; otherwise run them and test as before.
    maybe = [f.axis for f, _ in fits if f.kind == "cylinder" and f.axis is not None]
    if any(p is not None for _, p in fits) and not all(
            _axis_angle_deg(a, b) <= _MAX_AXIS_ANGLE_DEG for i, a in enumerate(maybe) for b in maybe[:i]):
        fits = [(p.resolve() if p is not None else f, None) for f, p in fits]
    axes = [f.axis for f, _ in fits if f.kind == "cylinder" and f.axis is not None]
    for a in axes[1:]:
        if _axis_angle_deg(a, axes[0]) > _MAX_AXIS_ANGLE_DEG:
            return IRREGULAR
    return CURVED


def _axis_angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(min(1.0, abs(float(a @ b))))))
