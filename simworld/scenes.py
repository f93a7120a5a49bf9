"""Simulated reassembly scenes with known ground truth (benchmarks of experiments 4-6).

A scene is built from the data generator's geometry: a parametric object is broken (complete or
partial Voronoi fracture), every fragment is laid on a stable resting face of its convex hull, and
its top-down silhouette is rasterised orthographically (this stands in for the camera's visual
mask, with an exactly known pose). Tactile profiles are pressed along the fracture edges with the
GelSight simulator and reconstructed with ``reassembly.tactile``.

Frames (consistent with ``reassembly.geometry``):

* table frame: metres, z up, fragments resting on z = 0;
* fragment frame: the mask image scaled to mm, i.e. pixel (c, r) -> (c, r) * mm_per_px. The mask is
  the table's xy plane translated (no flip), so fragment mm = table mm - ``offset_mm``;
* object frame: the intact object's xy plane in mm. ``gt_pose`` maps fragment mm -> object mm; for a
  fragment lying upside down it contains a reflection (``flipped``).

Only numpy, OpenCV and trimesh here (plus the data generator's geometry, which adds manifold3d);
no torch, no Blender.

One module of ~480 lines on purpose: breaking, laying, rendering, pressing and the ground-truth helpers
share the frame conventions above, and every benchmark and the sim rig import them together; split
apart, each piece would need the conventions restated.
"""
from __future__ import annotations

import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np
import trimesh
from scipy.spatial import cKDTree

from core.materials import MATERIALS
from core.tactile import TactileProfile
from datagen.geometry.fracture import FractureConfig, fracture_object
from datagen.geometry.objects import make_object
from datagen.geometry.relief import RELIEF_AMPLITUDE_MM, FaceRelief
from datagen.placement import resting_poses
from datagen.tactile_sim import Contact, SimConfig, simulate_press
from reassembly.contour import FusedContour, FusionConfig, fuse_contour, visual_contour_mm
from reassembly.geometry import apply_transform, make_transform, tangents_and_inward_normals
from reassembly.tactile import default_calibration, reconstruct

# Flat-ish objects: the paper's reassembly handles fragments lying flat on the table. Dishes are
# made plate-like (low wall, wide base) so most of a fragment's outline is a true 2D contour.
FLAT_RANGES: dict[str, dict[str, tuple[float, float]]] = {
    "dish": {"height": (0.008, 0.012), "base_frac": (0.75, 0.85), "radius": (0.07, 0.1)},
    "lid": {"skirt_height": (0.005, 0.007), "knob_height": (0.008, 0.01)},
    "pane": {"width": (0.08, 0.16), "depth": (0.08, 0.16)},
}


@dataclass(frozen=True)
class MaterialModel:
    """How a material changes the simulated fragment's geometry.

    Here: the fracture surface (brittle glass and crystal break with fine, sharp waviness, acrylic
    and plastic with coarser, larger-amplitude tearing) and the object's thickness; the fracture
    faces' fine relief is scaled per material too (``datagen.geometry.relief.RELIEF_AMPLITUDE_MM``).
    The material can also enter the tactile physics: ``SimConfig.material`` makes the GelSight
    simulator round the edges, add conchoidal ripples and micro-roughness, and let a compliant
    fragment yield (``datagen.tactile_sim.material``). The presses of :class:`TactileSampling` use
    ``TactileSampling.sim``, whose default leaves ``material`` at None (the geometry-only
    simulator). These values are a modelling assumption, not measurements.
    """

    jagged_amplitude_m: float
    jagged_resolution_m: float
    thickness_scale: float = 1.0


MATERIAL_MODELS: dict[str, MaterialModel] = {
    "glass": MaterialModel(0.0008, 0.003),
    "acrylic": MaterialModel(0.0012, 0.005, 1.1),
    "colored_crystal": MaterialModel(0.0006, 0.0025, 1.2),
    "colorless_crystal": MaterialModel(0.0006, 0.0025, 1.2),
    "plastic": MaterialModel(0.0015, 0.006, 0.9),
}
assert set(MATERIAL_MODELS) == set(MATERIALS)

_THICKNESS_PARAM = {"pane": "thickness", "lid": "thickness", "dish": "wall", "bowl": "wall"}


@dataclass
class SimFragment:
    """One fragment as the camera sees it, with its ground truth."""

    id: str
    parent: str
    material: str
    kind: str
    is_body: bool
    mesh_table: trimesh.Trimesh  # metres, resting on z = 0
    mask: np.ndarray  # bool silhouette
    fracture_mask: np.ndarray  # bool: pixels covered by fractured faces (the broken outline)
    mm_per_px: float
    offset_mm: np.ndarray  # table mm of mask pixel (0, 0)
    gt_pose: np.ndarray  # 3x3: fragment mm -> object mm
    flipped: bool
    tilt_deg: float  # angle between the resting orientation and the in-object orientation (mod flip)
    planar_rms_mm: float  # RMS of the 2D fit of gt_pose (0 for a fragment lying exactly flat)
    meta: dict = field(default_factory=dict)

    def contour_mm(self, spacing_mm: float = 0.5) -> np.ndarray:
        return visual_contour_mm(self.mask, self.mm_per_px, spacing_mm)

    def fracture_flags(self, points_mm: np.ndarray, tol_px: int = 2) -> np.ndarray:
        """True where a contour point lies on the broken part of the outline (ground truth).

        Each point takes the label of the nearest silhouette boundary pixel: a fused contour's touch
        points lie up to ~2 mm inside the silhouette (the half-depth edge of a slanted break), where
        a pixel lookup would call them intact outline.
        """
        k = np.ones((2 * tol_px + 1,) * 2, np.uint8)
        near = cv2.dilate(self.fracture_mask.astype(np.uint8), k).astype(bool)
        m = self.mask.astype(np.uint8)
        edge = np.argwhere(m & ~cv2.erode(m, np.ones((3, 3), np.uint8)).astype(bool))  # (row, col)
        if len(edge) == 0:
            return np.zeros(len(points_mm), dtype=bool)
        px = np.asarray(points_mm, dtype=float) / self.mm_per_px
        _, j = cKDTree(edge[:, ::-1].astype(float)).query(px, k=1)
        return near[edge[j, 0], edge[j, 1]]


@dataclass
class SimObject:
    """A broken object: its fragments (partial mode: body first) and how it was made."""

    name: str
    kind: str
    material: str
    mode: str
    fragments: list[SimFragment]
    meta: dict = field(default_factory=dict)


# --------------------------------------------------------------------------- rendering


def render_silhouette(vertices_mm: np.ndarray, faces: np.ndarray, mm_per_px: float, pad_px: int = 8,
                      offset_mm: np.ndarray | None = None,
                      shape: tuple[int, int] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Orthographic top-down mask: the union of all projected triangles (xy of ``vertices_mm``).

    Triangles are filled one by one with ``fillConvexPoly``: one ``fillPoly`` call over many
    polygons would fill by parity and punch holes where projected triangles overlap. Sub-pixel
    vertex positions (``shift``) keep the rasterisation faithful to 1/16 px.
    """
    xy = np.asarray(vertices_mm, dtype=float)[:, :2]
    if offset_mm is None:
        offset_mm = np.floor(xy.min(axis=0) / mm_per_px - pad_px) * mm_per_px
    if shape is None:
        size = np.ceil((xy.max(axis=0) - offset_mm) / mm_per_px + pad_px).astype(int) + 1
        shape = (int(size[1]), int(size[0]))
    img = np.zeros(shape, np.uint8)
    shift = 4
    px = np.round((xy - offset_mm) / mm_per_px * (1 << shift)).astype(np.int32)
    for tri in px[np.asarray(faces)]:
        cv2.fillConvexPoly(img, tri.reshape(3, 1, 2), 1, lineType=cv2.LINE_8, shift=shift)
    return img.astype(bool), np.asarray(offset_mm, dtype=float)


def _fit_rigid_2d(src: np.ndarray, dst: np.ndarray, allow_reflection: bool) -> tuple[np.ndarray, float]:
    """Least-squares 2D rigid (or reflected) transform src -> dst, and its RMS residual."""
    ms, md = src.mean(axis=0), dst.mean(axis=0)
    U, _, Vt = np.linalg.svd((src - ms).T @ (dst - md))
    R = (U @ Vt).T
    if np.linalg.det(R) < 0 and not allow_reflection:
        Vt[-1] *= -1
        R = (U @ Vt).T
    T = np.eye(3)
    T[:2, :2] = R
    T[:2, 2] = md - R @ ms
    rms = float(np.sqrt(np.mean(np.sum((apply_transform(T, src) - dst) ** 2, axis=1))))
    return T, rms


# --------------------------------------------------------------------------- placement


def _rot_z(angle: float) -> np.ndarray:
    T = np.eye(4)
    c, s = np.cos(angle), np.sin(angle)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def choose_rest(mesh: trimesh.Trimesh, to_parent: np.ndarray, rng: np.random.Generator,
                orientation: str = "upright", max_tilt_deg: float = 30.0) -> tuple[np.ndarray, float]:
    """A stable resting pose (4x4 local -> table, before yaw) and its tilt from the in-object pose.

    ``stable``: a pose drawn by the quasi-static probabilities (fragments dropped on the table; may
    land upside down or on an edge). ``flat``: the same, restricted to poses lying face up or face down.
    ``most_stable``: the most probable pose. ``upright``: the most probable pose
    within ``max_tilt_deg`` of the fragment's orientation in the intact object -- what a robot
    that puts fragments down face up produces, and the only case a 2D reassembly can mate
    without flipping; falls back to the in-object orientation itself when no such pose is stable.
    """
    # A robot putting a piece down face up needs no tipping margin (datagen.placement.MIN_TIPPING_DEG is
    # for pieces dropped on the table); without it the upright poses are the ones exp4-6 always had.
    poses, probs = resting_poses(mesh, min_tipping_deg=0.0) if orientation == "upright" else resting_poses(mesh)
    parent_rot = to_parent[:3, :3]

    def tilt(pose: np.ndarray) -> float:
        z = (pose[:3, :3] @ parent_rot.T)[2, 2]  # object z axis seen in the table frame
        return float(np.degrees(np.arccos(np.clip(abs(z), -1.0, 1.0))))

    if orientation == "stable":
        k = int(rng.choice(len(poses), p=probs))
        return poses[k], tilt(poses[k])
    if orientation == "flat":  # dropped, but lying on a face (up or down), not standing on an edge
        flat = [i for i, p in enumerate(poses) if tilt(p) <= max_tilt_deg]
        if flat:
            w = probs[flat] / probs[flat].sum()
            k = flat[int(rng.choice(len(flat), p=w))]
            return poses[k], tilt(poses[k])
        return poses[0], tilt(poses[0])
    if orientation == "most_stable":
        return poses[0], tilt(poses[0])
    if orientation != "upright":
        raise ValueError(f"choose_rest: orientation must be upright, flat, stable or most_stable, got {orientation!r}")
    for pose in poses:  # sorted by probability
        z = (pose[:3, :3] @ parent_rot.T)[2, 2]
        if z > 0 and tilt(pose) <= max_tilt_deg:
            return pose, tilt(pose)
    pose = np.eye(4)
    pose[:3, :3] = parent_rot  # the in-object orientation, resting on its lowest point
    return pose, 0.0


def place_fragment(mesh: trimesh.Trimesh, to_parent: np.ndarray, rng: np.random.Generator, mm_per_px: float,
                   orientation: str = "upright", yaw: float | None = None) -> dict:
    """Lay a fragment on the table at a random yaw and render its silhouette and fracture masks."""
    rest, tilt_deg = choose_rest(mesh, to_parent, rng, orientation)
    pose = _rot_z(rng.uniform(0, 2 * np.pi) if yaw is None else yaw) @ rest
    verts = trimesh.transform_points(mesh.vertices, pose)
    pose[2, 3] -= verts[:, 2].min()
    # A random sub-pixel position: masks of the same fragment never share a pixel grid.
    pose[:2, 3] += rng.uniform(0.0, mm_per_px / 1000.0, 2) - verts[:, :2].mean(axis=0)
    table = trimesh.Trimesh(trimesh.transform_points(mesh.vertices, pose), mesh.faces, process=False)
    return {"pose": pose, "table": table, "tilt_deg": tilt_deg}


def _sim_fragment(frag_id: str, parent: str, material: str, kind: str, frag, rng: np.random.Generator,
                  mm_per_px: float, orientation: str) -> SimFragment:
    placed = place_fragment(frag.mesh, frag.to_parent, rng, mm_per_px, orientation)
    table: trimesh.Trimesh = placed["table"]
    v_mm = np.asarray(table.vertices) * 1000.0
    mask, offset = render_silhouette(v_mm, table.faces, mm_per_px)
    fr_faces = np.asarray(table.faces)[np.asarray(frag.fractured_faces, dtype=bool)]
    fmask = render_silhouette(v_mm, fr_faces, mm_per_px, offset_mm=offset, shape=mask.shape)[0] if len(fr_faces) \
        else np.zeros_like(mask)
    # Ground truth: fragment mm -> object mm, fitted on the vertices (exact for a flat-lying piece).
    obj_mm = trimesh.transform_points(frag.mesh.vertices, frag.to_parent)[:, :2] * 1000.0
    flipped = bool((placed["pose"][:3, :3] @ frag.to_parent[:3, :3].T)[2, 2] < 0)
    gt, rms = _fit_rigid_2d(v_mm[:, :2] - offset, obj_mm, allow_reflection=flipped)
    # 3D ground truth for the side-press simulation (simworld.face_presses): table -> object frame, and
    # which faces are broken (the relief lives on those).
    table_to_object = frag.to_parent @ np.linalg.inv(placed["pose"])
    meta = {"n_faces": len(table.faces), "table_to_object": table_to_object,
            "fractured_faces": np.asarray(frag.fractured_faces, dtype=bool)}
    return SimFragment(frag_id, parent, material, kind, bool(frag.is_body), table, mask, fmask, mm_per_px, offset,
                       gt, flipped, placed["tilt_deg"], rms, meta)


def break_object(name: str, kind: str, material: str, rng: np.random.Generator, mode: str = "complete",
                 mm_per_px: float = 0.25, pieces: tuple[int, int] = (4, 6), orientation: str = "upright",
                 ranges: Mapping[str, Mapping[str, Sequence[float]]] | None = None,
                 geometry_seed: int | None = None, jagged_scale: float = 1.0,
                 relief_scale: float = 1.0) -> SimObject:
    """Make, break and lay out one object.

    ``geometry_seed`` (when given) draws the object and its fracture from its own generator, so two
    calls with the same seed and different ``jagged_scale`` give near-duplicate fragment sets (the
    paper's shape-similar pairs of two materials); placement still uses ``rng``.

    Every fragment's ``meta["relief"]`` is the object's fracture-face relief (``datagen.geometry.relief``,
    amplitude ``RELIEF_AMPLITUDE_MM[material] * relief_scale``). Its generator is seeded from the object's
    name and ``geometry_seed`` and never draws from ``rng``, so scenes without side presses are unchanged.
    """
    model = MATERIAL_MODELS[material]
    merged = {k: dict(v) for k, v in FLAT_RANGES.items()}
    for k, v in (ranges or {}).items():
        merged.setdefault(k, {}).update(v)
    tp = _THICKNESS_PARAM.get(kind)
    if tp is not None and model.thickness_scale != 1.0:
        from datagen.geometry.objects import DEFAULT_RANGES
        lo, hi = merged.get(kind, {}).get(tp, DEFAULT_RANGES[kind][tp])
        merged.setdefault(kind, {})[tp] = (lo * model.thickness_scale, hi * model.thickness_scale)
    grng = rng if geometry_seed is None else np.random.default_rng(geometry_seed)
    obj = make_object(kind, grng, {kind: merged.get(kind, {})})
    # ``pieces``: Voronoi cells (complete) or pieces to detach (partial).
    counts = {"seed_count": pieces} if mode == "complete" else {"partial_pieces": pieces}
    cfg = FractureConfig(mode=mode, jagged_amplitude=model.jagged_amplitude_m * jagged_scale,
                         jagged_resolution=model.jagged_resolution_m, **counts)
    res = fracture_object(obj, cfg, grng)
    frags = [_sim_fragment(f"{name}_{'B' if f.is_body else f.index}", name, material, kind, f, rng, mm_per_px,
                           orientation) for f in res.fragments]
    relief_seed = zlib.crc32(f"{name}/{geometry_seed}".encode())
    relief = FaceRelief.random(RELIEF_AMPLITUDE_MM[material] * relief_scale, np.random.default_rng(relief_seed))
    for f in frags:
        f.meta["relief"] = relief
    return SimObject(name, kind, material, mode, frags,
                     {"params": obj.params, "dropped": len(res.dropped), "geometry_seed": geometry_seed,
                      "jagged_amplitude_m": cfg.jagged_amplitude, "relief": relief.to_json()})


def replace_on_table(frag: SimFragment, rng: np.random.Generator, orientation: str = "flat",
                     mm_per_px: float | None = None) -> SimFragment:
    """The same physical fragment dropped again (new stable pose, yaw, sub-pixel offset): a query view."""
    mpp = frag.mm_per_px if mm_per_px is None else mm_per_px
    # mesh_table is the fragment in its previous placement; treat that as the local frame.
    to_parent = np.eye(4)  # only used for the tilt/upright logic, which a query view does not need
    placed = place_fragment(frag.mesh_table, to_parent, rng, mpp, orientation)
    table: trimesh.Trimesh = placed["table"]
    v_mm = np.asarray(table.vertices) * 1000.0
    mask, offset = render_silhouette(v_mm, table.faces, mpp)
    # gt: new fragment mm -> old fragment mm -> object mm
    old_mm = np.asarray(frag.mesh_table.vertices)[:, :2] * 1000.0 - frag.offset_mm
    flip = bool(placed["pose"][2, 2] < 0)
    to_old, rms = _fit_rigid_2d(v_mm[:, :2] - offset, old_mm, allow_reflection=flip)
    gt = frag.gt_pose @ to_old
    meta = dict(frag.meta)
    if "table_to_object" in meta:  # new table -> old table -> object
        meta["table_to_object"] = np.asarray(meta["table_to_object"]) @ np.linalg.inv(placed["pose"])
    return SimFragment(frag.id, frag.parent, frag.material, frag.kind, frag.is_body, table, mask,
                       np.zeros_like(mask), mpp, offset, gt, bool(np.linalg.det(gt[:2, :2]) < 0),
                       placed["tilt_deg"], rms, meta)


def degrade_mask(mask: np.ndarray, rng: np.random.Generator, amplitude_px: float, scale_px: float = 12.0) -> np.ndarray:
    """A segmentation-like mask: the boundary moved in and out by a smooth random field.

    The signed distance to the boundary is offset by Gaussian-smoothed noise of standard deviation
    ``amplitude_px`` and correlation length ``scale_px``: a network's mask errs in smooth bulges, not
    in salt-and-pepper pixels.
    """
    if amplitude_px <= 0:
        return mask.copy()
    m = mask.astype(np.uint8)
    sd = cv2.distanceTransform(m, cv2.DIST_L2, 5) - cv2.distanceTransform(1 - m, cv2.DIST_L2, 5)
    noise = cv2.GaussianBlur(rng.normal(size=mask.shape).astype(np.float32), (0, 0), scale_px)
    noise *= amplitude_px / max(float(noise.std()), 1e-9)
    out = (sd + noise) > 0
    n, labels, stats, _ = cv2.connectedComponentsWithStats(out.astype(np.uint8), connectivity=8)
    if n > 2:  # keep the main body, as a detector's instance mask would
        out = labels == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    return out


# --------------------------------------------------------------------------- tactile sampling


@dataclass
class TactileSampling:
    """Where and how the edge presses are made."""

    spacing_mm: float = 12.0  # press centres along the broken outline
    inset_mm: float = 3.5  # sensor centre this far inside the edge (the frame is ~20 x 15 mm)
    depth_mm: tuple[float, float] = (0.4, 1.0)
    rotation_jitter_deg: float = 5.0
    pose_noise_mm: float = 0.3  # robot / hand-eye error of the sensor pose, corrected by the fusion ICP
    pose_noise_deg: float = 1.0
    reconstruct: bool = True  # False: the simulator's ground-truth maps
    min_run_mm: float = 6.0  # broken outline runs shorter than this are not sampled
    border_px: int = 3  # contact boundary this close to the frame border is not an edge
    sim: SimConfig = field(default_factory=SimConfig)


def _sensor_pose(point_mm: np.ndarray, rotation: float, sim: SimConfig, offset_mm: np.ndarray) -> np.ndarray:
    """Sensor pixels -> fragment mm for a press straight down (direction -z) at ``point_mm`` (table)."""
    from datagen.tactile_sim import sensor_axes

    axes = sensor_axes(np.array([0.0, 0.0, -1.0]), rotation)
    s = sim.sensor.mm_per_px
    ex, ey = axes[0, :2], axes[1, :2]
    c0 = np.array([(sim.sensor.width_px - 1) / 2.0, (sim.sensor.height_px - 1) / 2.0])
    P = np.eye(3)
    P[:2, 0], P[:2, 1] = ex * s, ey * s
    P[:2, 2] = point_mm - offset_mm - P[:2, :2] @ c0
    return P


def sample_edge_profiles(frag: SimFragment, rng: np.random.Generator,
                         cfg: TactileSampling | None = None) -> list[TactileProfile]:
    """Press the GelSight along the fragment's broken outline, top-down, as a gripper pinching the edge.

    The sensor's image x axis follows the local edge tangent; each press's pose (sensor pixels ->
    fragment mm) is the true pose perturbed by the robot's pose error, which the contour fusion has
    to correct. Reconstruction uses the simulator's contact mask (standing in for the learned
    contact segmentation: the thresholded mask misses flat-topped contacts, see docs/tactile.md).
    """
    cfg = cfg or TactileSampling()
    contour = frag.contour_mm(0.5)
    broken = frag.fracture_flags(contour)
    tangent, inward = tangents_and_inward_normals(contour)
    from reassembly.matching.edgeset import _circular_runs

    cal = default_calibration() if cfg.reconstruct else None
    z_top = float(frag.mesh_table.bounds[1, 2])
    profiles: list[TactileProfile] = []
    step = max(int(round(cfg.spacing_mm / 0.5)), 1)
    for run in _circular_runs(broken):
        if len(run) * 0.5 < cfg.min_run_mm:
            continue
        start = int(rng.integers(0, min(step, len(run))))
        for i in run[start::step]:
            centre = contour[i] + cfg.inset_mm * inward[i] + frag.offset_mm  # table mm
            rot = float(np.arctan2(tangent[i, 0], tangent[i, 1]))  # ex = (sin r, cos r) along the tangent
            rot += np.radians(cfg.rotation_jitter_deg) * rng.uniform(-1, 1)
            contact = Contact(point=np.array([*centre / 1000.0, z_top + 0.002]), direction=np.array([0.0, 0.0, -1.0]),
                              rotation_rad=rot, depth_mm=float(rng.uniform(*cfg.depth_mm)))
            try:
                sample = simulate_press(frag.mesh_table, contact, rng, cfg.sim)
            except ValueError:
                continue  # the sensor window missed the fragment
            if sample.contact_mask.sum() < 50:
                continue
            if cfg.reconstruct:
                prof = reconstruct(sample.rgb, sample.background, cal, contact_mask=sample.contact_mask)
            else:
                prof = sample.to_profile()
            # The frame border is where the view ends, not where the fragment does: drop the contact
            # boundary there (edge_mask counts it), or the fusion would register straight border lines.
            b = cfg.border_px
            prof.edge_mask[:b, :] = prof.edge_mask[-b:, :] = False
            prof.edge_mask[:, :b] = prof.edge_mask[:, -b:] = False
            true_pose = _sensor_pose(centre, rot, cfg.sim, frag.offset_mm)
            err = make_transform(np.radians(cfg.pose_noise_deg) * rng.normal(),
                                 *(cfg.pose_noise_mm * rng.normal(size=2)))
            # The error acts about the press centre (the gripper's frame), not the mask origin.
            c = centre - frag.offset_mm
            err = make_transform(0.0, *c) @ err @ make_transform(0.0, *(-c))
            prof.pose = err @ true_pose
            prof.meta.update(true_pose=true_pose.tolist(), contour_index=int(i))
            profiles.append(prof)
    return profiles


def fused_contour(frag: SimFragment, profiles: Sequence[TactileProfile],
                  config: FusionConfig | None = None) -> FusedContour:
    return fuse_contour(frag.mask, frag.mm_per_px, list(profiles), config)


def vision_contour(frag: SimFragment, spacing_mm: float = 0.5) -> tuple[FusedContour, np.ndarray]:
    """Vision-only contour and its ground-truth broken-outline flags (the ``use`` mask for matching)."""
    pts = frag.contour_mm(spacing_mm)
    return FusedContour.from_points(pts), frag.fracture_flags(pts)


# Fragments sharing at least this much outline in the intact object are mates (``true_neighbours``).
MATE_MIN_SHARED_MM = 8.0


def shared_outline_mm(frags: Sequence[SimFragment], tol_mm: float = 1.0) -> dict[tuple[str, str], float]:
    """Every pair of fragments (ids sorted) with the length of outline they share in the object frame (mm).

    A point of one outline within ``tol_mm`` of the other's counts, on a 0.5 mm resampling; 0 for pairs
    that do not touch. The length grades the pair: long shared breaks make mates, a few mm a pair that
    meets across a thin wall or at a corner, none strangers.
    """
    from scipy.spatial import cKDTree

    world = {f.id: apply_transform(f.gt_pose, f.contour_mm(0.5)) for f in frags}
    ids = sorted(world)
    out = {}
    for i, a in enumerate(ids):
        tree = cKDTree(world[a])
        for b in ids[i + 1:]:
            d, _ = tree.query(world[b], k=1)
            out[(a, b)] = float((d < tol_mm).sum() * 0.5)
    return out


def true_neighbours(frags: Sequence[SimFragment], tol_mm: float = 1.0,
                    min_shared_mm: float = MATE_MIN_SHARED_MM) -> list[tuple[str, str]]:
    """Pairs of fragments (ids sorted) whose outlines touch in the object frame over >= min_shared_mm."""
    return [pair for pair, mm in shared_outline_mm(frags, tol_mm).items() if mm >= min_shared_mm]


def gt_pair_transform(a: SimFragment, b: SimFragment) -> np.ndarray:
    """Ground-truth transform b's fragment mm -> a's fragment mm (what ``match_pair(a, b)`` estimates)."""
    from reassembly.geometry import invert_transform

    return invert_transform(a.gt_pose) @ b.gt_pose


def pose_error(T_est: np.ndarray, T_true: np.ndarray, frag: SimFragment) -> tuple[float, float]:
    """(rotation deg, translation mm at the fragment's centroid) of an estimated transform of ``frag``."""
    from reassembly.geometry import transform_error

    return transform_error(T_est, T_true, at=frag.contour_mm(1.0).mean(axis=0))


__all__ = ["FLAT_RANGES", "MATE_MIN_SHARED_MM", "MATERIAL_MODELS", "MaterialModel", "SimFragment", "SimObject",
           "TactileSampling", "gt_pair_transform", "pose_error",
           "break_object", "choose_rest", "degrade_mask", "fused_contour", "place_fragment", "render_silhouette",
           "replace_on_table", "sample_edge_profiles", "shared_outline_mm", "true_neighbours", "vision_contour"]
