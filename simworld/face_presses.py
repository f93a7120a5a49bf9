"""Simulated side presses on the fracture faces of a ``SimFragment`` (see :mod:`simworld.scenes`).

The gripper's gel is held vertical and pressed horizontally against the broken edge, as the rig does
(``reassembly.side_press``): it images the fracture face across the thickness and along the edge. The
frame is rendered by the GelSight simulator from the fragment's mesh, with the fracture faces displaced
by the object's fine relief (``datagen.geometry.relief``: hackle and rib marks, complementary on the two
mates), then reconstructed by ``reassembly.tactile.reconstruct`` exactly as a real frame would be.

Sensor frame of a press (``datagen.tactile_sim.sensor_axes`` with rotation 0 and a horizontal press
direction): image columns run horizontally along the edge, rows run straight up; the robot's belief of
the press pose carries its pose error (0.3 mm / 1 deg by default).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from datagen.tactile_sim import Contact, SimConfig, sensor_axes, simulate_from_penetration
from datagen.tactile_sim.depth import mesh_to_sensor_mm, rasterize_depth
from reassembly import _validate as v
from reassembly.edge_sampling import EdgeSamplingConfig, plan_edge_sampling
from reassembly.face_match import FaceConfig, FacePatch, face_patch, touched_outline
from reassembly.geometry import vertex_lengths
from reassembly.tactile import default_calibration, reconstruct
from simworld.scenes import SimFragment


@dataclass
class FacePressConfig:
    """Where and how the side presses are made."""

    standoff_mm: float = 4.0  # the sensor starts this far outside the outline and advances to touch
    # press depth past first touch (the AG-95's gel squeeze, hardware/sim/world.py)
    depth_mm: tuple[float, float] = (0.6, 1.1)
    # Arcs no frame touched (a recess of the undulating face behind the pad's first contact) are pressed
    # again this many times, harder (the AG-95 at full force squeezes the gel by up to ~1.2-1.4 mm).
    retouch_passes: int = 1
    retouch_depth_mm: tuple[float, float] = (1.1, 1.4)
    pose_noise_mm: float = 0.3
    pose_noise_deg: float = 1.0
    min_contact_px: int = 400
    reconstruct: bool = True  # False: the simulator's ground-truth height (no optics, no noise)
    relief: bool = True  # False: the faces as the mesh has them (no hackle or rib marks), a control
    # A face slanted against the vertical gel meets it along a narrow band at the face's top or bottom
    # edge, too narrow for a usable patch (demo panes: faces 45-55 deg off vertical kept 0 mm2 after the
    # erosion). The first frame shows the slant: the indentation falls off across the thickness at
    # tan(slant) mm per mm. A press whose patch keeps less than ``tilt_min_area_mm2`` is made again with
    # the gel tilted by that slant (up to ``max_tilt_deg``: the wrist's reach with the fingers level); the
    # tilted frame is added beside the narrow one. 0 passes: vertical presses only.
    tilt_passes: int = 1
    tilt_min_area_mm2: float = 30.0
    max_tilt_deg: float = 40.0
    sim: SimConfig = field(default_factory=SimConfig)
    face: FaceConfig = field(default_factory=FaceConfig)
    plan: EdgeSamplingConfig = field(default_factory=EdgeSamplingConfig)

    def __post_init__(self) -> None:
        v.positive(self, "standoff_mm")
        if not (isinstance(self.retouch_passes, int) and self.retouch_passes >= 0):
            v.fail(self, "retouch_passes", "must be an integer >= 0", self.retouch_passes)
        if not (isinstance(self.tilt_passes, int) and self.tilt_passes >= 0):
            v.fail(self, "tilt_passes", "must be an integer >= 0", self.tilt_passes)
        if not (isinstance(self.max_tilt_deg, int | float) and 0 <= self.max_tilt_deg < 90):
            v.fail(self, "max_tilt_deg", "must be in [0, 90)", self.max_tilt_deg)
        v.non_negative(self, "pose_noise_mm", "pose_noise_deg", "tilt_min_area_mm2")


def _press_depth_with_relief(frag: SimFragment, contact: Contact, cfg: FacePressConfig) -> np.ndarray:
    """Depth (mm, sensor frame) of the fragment's surface per pixel, fracture faces displaced by the relief."""
    sensor = cfg.sim.sensor
    mesh = frag.mesh_table
    verts = mesh_to_sensor_mm(mesh, contact)
    faces = np.asarray(mesh.faces)
    depth = rasterize_depth(verts, faces, sensor)
    relief = frag.meta.get("relief")
    broken = frag.meta.get("fractured_faces")
    if not cfg.relief or relief is None or broken is None or not np.any(broken):
        return depth
    depth_broken = rasterize_depth(verts, faces[np.asarray(broken, dtype=bool)], sensor)
    on_face = np.isfinite(depth) & np.isfinite(depth_broken) & (depth_broken <= depth + 1e-4)
    if not on_face.any():
        return depth
    axes = sensor_axes(contact.direction, contact.rotation_rad)
    xg, yg = sensor.pixel_grid_mm()
    d = np.where(np.isfinite(depth), depth, np.nan)
    # Surface normal towards the gel (outward) from the depth map's slopes, in the sensor frame.
    gy, gx = np.gradient(d, sensor.mm_per_px)
    n_s = np.stack([gx, gy, -np.ones_like(gx)], axis=-1)
    n_s /= np.linalg.norm(n_s, axis=-1, keepdims=True)
    idx = np.flatnonzero(on_face & np.isfinite(n_s).all(axis=-1))
    p_s = np.column_stack([xg.ravel()[idx], yg.ravel()[idx], d.ravel()[idx]])  # mm
    p_table = np.asarray(contact.point) + (p_s @ axes) / 1000.0  # metres
    to_obj = np.asarray(frag.meta["table_to_object"], dtype=np.float64)
    p_obj = p_table @ to_obj[:3, :3].T + to_obj[:3, 3]
    n_obj = (n_s.reshape(-1, 3)[idx] @ axes) @ to_obj[:3, :3].T
    disp = relief.displacement(p_obj, n_obj)  # mm, outward
    cos = np.maximum(np.abs(n_s.reshape(-1, 3)[idx, 2]), 0.5)
    out = depth.ravel().copy()
    out[idx] -= disp / cos  # outward = towards the gel = smaller depth
    return out.reshape(depth.shape)


def face_height_range(frag: SimFragment, point_mm: np.ndarray, radius_mm: float = 3.0) -> tuple[float, float]:
    """Table heights (m) of the fracture face near outline point ``point_mm`` (fragment mm).

    The gel is aimed at the face's mid-height there, and the patch's z is measured from it: the rig
    reads the top surface at the edge from the RGB-D camera and knows the sheet's thickness. The
    fragment's bounding box is not that height where a piece carries a lid's skirt or knob (its
    presses missed the plate's faces), and its middle is not the same height on two mates.
    """
    mesh = frag.mesh_table
    lo, hi = (float(x) for x in mesh.bounds[:, 2])
    broken = frag.meta.get("fractured_faces")
    if broken is None or not np.any(broken):
        return lo, hi
    tri = np.asarray(mesh.vertices)[np.asarray(mesh.faces)[np.asarray(broken, dtype=bool)]]  # (F, 3, 3) m
    xy_mm = tri[:, :, :2].mean(axis=1) * 1000.0 - frag.offset_mm
    near = np.linalg.norm(xy_mm - point_mm[None, :], axis=1) < radius_mm
    if not near.any():
        return lo, hi
    z = tri[near][:, :, 2]
    return float(z.min()), float(z.max())


def slope_across(height_mm: np.ndarray, contact_mask: np.ndarray, mm_per_px: float, rows_up: bool) -> float | None:
    """How fast the indentation grows up the thickness (mm per mm; None with too little contact).

    Against a flat face leaning by ``a`` from the gel's plane the indentation changes by tan(a) per mm
    across the band: a plane fit of height over the contact gives it. Positive: deeper higher up (the
    face's top stands out), so the gel must tilt to press upwards."""
    rr, cc = np.nonzero(np.asarray(contact_mask, dtype=bool))
    if len(rr) < 50 or np.ptp(rr) < 3:
        return None
    z = (rr if rows_up else -rr).astype(np.float64) * mm_per_px
    s_ = cc.astype(np.float64) * mm_per_px
    basis = np.column_stack([np.ones_like(z), z - z.mean(), s_ - s_.mean()])
    coef, *_ = np.linalg.lstsq(basis, np.asarray(height_mm, dtype=np.float64)[rr, cc], rcond=None)
    return float(coef[1])


def press_face(frag: SimFragment, point_mm: np.ndarray, inward: np.ndarray, rng: np.random.Generator,
               cfg: FacePressConfig | None = None, cal=None, tilt_deg: float = 0.0) -> FacePatch | None:
    """One side press at fragment-mm outline point ``point_mm``, pressing along unit ``inward``.

    ``tilt_deg``: the press direction turned up (> 0) or down out of the horizontal, to meet a slanted
    face square on; the gel starts ``standoff_mm`` back along that direction from the face's mid-height.
    The patch's rows then run up the face's slope, and its recess is converted to the horizontal offset
    of the face that the matcher compares (a plane moved by d shifts along the tilted press by d cos t).
    """
    cfg = cfg or FacePressConfig()
    sensor = cfg.sim.sensor
    inward = np.asarray(inward, dtype=np.float64) / np.linalg.norm(inward)
    lo, hi = face_height_range(frag, np.asarray(point_mm, dtype=np.float64))
    z_mid = 0.5 * (lo + hi)
    ct, st = np.cos(np.radians(tilt_deg)), np.sin(np.radians(tilt_deg))
    centre_table_mm = np.asarray(point_mm) + frag.offset_mm - cfg.standoff_mm * ct * inward
    direction = np.array([ct * inward[0], ct * inward[1], st])
    contact = Contact(point=np.array([*(centre_table_mm / 1000.0), z_mid - cfg.standoff_mm * st / 1000.0]),
                      direction=direction, rotation_rad=0.0, depth_mm=float(rng.uniform(*cfg.depth_mm)))
    depth = _press_depth_with_relief(frag, contact, cfg)
    finite = np.isfinite(depth)
    if not finite.any():
        return None
    first = depth[finite].min()
    pen = np.where(finite, np.clip(contact.depth_mm - (depth - first), 0.0, contact.depth_mm), 0.0)
    sample = simulate_from_penetration(pen, rng, cfg.sim)
    if int(sample.contact_mask.sum()) < cfg.min_contact_px:
        return None
    if cfg.reconstruct:
        prof = reconstruct(sample.rgb, sample.background, cal or default_calibration(),
                           contact_mask=sample.contact_mask)
        height, mask = prof.height_mm, prof.contact_mask
    else:
        height, mask = sample.height_mm, sample.contact_mask
    axes = sensor_axes(contact.direction, contact.rotation_rad)
    axis = axes[0, :2] / np.linalg.norm(axes[0, :2])
    rows_up = bool(axes[1, 2] > 0)
    # What the robot believes: the true press pose perturbed by its pose error.
    ang = np.radians(cfg.pose_noise_deg) * rng.normal()
    c, s = np.cos(ang), np.sin(ang)
    rot = np.array([[c, -s], [s, c]])
    # The patch sits where the gel first touched (the finger's stroke at contact tells the robot).
    face_mm = centre_table_mm - frag.offset_mm + first * ct * inward
    centre_belief = face_mm + cfg.pose_noise_mm * rng.normal(size=2)
    z_centre = cfg.pose_noise_mm * rng.normal() / 3.0  # the press aims at the face's mid-height
    patch = face_patch(height, mask, sensor.mm_per_px, centre_belief, rot @ axis, rot @ inward, z_centre,
                       rows_up=rows_up, config=cfg.face)
    if patch.recess is not None and tilt_deg != 0.0:
        patch.recess = patch.recess / ct
    patch.meta.update(true_centre_mm=face_mm.tolist(), true_axis=axis.tolist(),
                      contact_px=int(mask.sum()), depth_mm=contact.depth_mm, tilt_deg=float(tilt_deg),
                      slope_across=slope_across(height, mask, sensor.mm_per_px, rows_up))
    return patch


def sample_face_presses(frag: SimFragment, rng: np.random.Generator, cfg: FacePressConfig | None = None,
                        contour_mm: np.ndarray | None = None, broken: np.ndarray | None = None,
                        report: dict | None = None, touch_tol_mm: float = 0.5) -> list[FacePatch]:
    """Side presses planned by ``plan_edge_sampling`` over the broken outline (ground-truth labels unless given).

    ``report`` (a dict) receives the plan (presses, grasps, planned coverage, rig seconds) and the
    coverage measured from the presses' actual contact: broken-outline points within ``touch_tol_mm`` of a
    touched column of some patch, as a share of the broken length, after the first pass and after the
    retouches. On an outline from a noisy mask the touched edge lies up to the noise off it: give the
    tolerance that much wider, or touched arcs read as gaps and are pressed again.
    """
    cfg = cfg or FacePressConfig()
    contour = frag.contour_mm(0.5) if contour_mm is None else np.asarray(contour_mm)
    flags = frag.fracture_flags(contour) if broken is None else np.asarray(broken, dtype=bool)
    length = vertex_lengths(contour)
    total = float(length[flags].sum())
    plan = plan_edge_sampling(contour, flags, cfg.plan)
    cal = default_calibration() if cfg.reconstruct else None
    out: list[FacePatch] = []

    def press_plan(p, c: FacePressConfig) -> None:
        for i, n in zip(p.indices, p.normals, strict=True):
            patch = press_face(frag, contour[i], n, rng, c, cal)
            if patch is not None:
                patch.meta.update(contour_index=int(i), press_inward=np.asarray(n, dtype=float).tolist())
                out.append(patch)

    press_plan(plan, cfg)
    first = touched_outline(contour, out, touch_tol_mm)
    touched, n_retouch = first, 0
    for _ in range(cfg.retouch_passes):
        gaps = flags & ~touched
        if length[gaps].sum() < cfg.plan.min_gain_mm:
            break
        again = plan_edge_sampling(contour, gaps, cfg.plan)
        n_retouch += len(again.indices)
        press_plan(again, replace(cfg, depth_mm=cfg.retouch_depth_mm))
        touched = touched_outline(contour, out, touch_tol_mm)
    n_tilt = 0
    for _ in range(cfg.tilt_passes):
        retilted = _tilt_pass(frag, contour, out, rng, cfg, cal)
        n_tilt += retilted
        if not retilted:
            break
    if n_tilt:
        touched = touched_outline(contour, out, touch_tol_mm)
    if report is not None:
        report.update(plan.to_json())
        def share(m: np.ndarray) -> float:
            return float(length[flags & m].sum() / total) if total > 0 else 1.0

        report.update(planned_coverage=plan.coverage, measured_coverage_first_pass=share(first),
                      measured_coverage=share(touched), retouch_presses=n_retouch, tilted_presses=n_tilt,
                      frames=len(out),
                      rig_seconds=plan.rig_seconds + (n_retouch + n_tilt) * cfg.plan.seconds_per_grasp)
    return out


def _tilt_pass(frag: SimFragment, contour: np.ndarray, patches: list[FacePatch], rng: np.random.Generator,
               cfg: FacePressConfig, cal) -> int:
    """Presses whose patch is narrow made again, tilted by the slant their frame shows; the tilted
    frames are appended to ``patches`` (the narrow one stays: it touched its columns too). Returns how
    many were pressed again."""
    n = 0
    for p in list(patches):
        slope = p.meta.get("slope_across")
        if (p.area_mm2() >= cfg.tilt_min_area_mm2 or slope is None or "contour_index" not in p.meta
                or p.meta.get("retilted")):
            continue
        tilt = float(np.clip(p.meta.get("tilt_deg", 0.0) + np.degrees(np.arctan(slope)),
                             -cfg.max_tilt_deg, cfg.max_tilt_deg))
        if abs(tilt - p.meta.get("tilt_deg", 0.0)) < 3.0:  # already square to the face
            continue
        i = int(p.meta["contour_index"])
        p.meta["retilted"] = True
        inward = np.asarray(p.meta["press_inward"], dtype=np.float64)
        again = press_face(frag, contour[i], inward, rng, replace(cfg, depth_mm=cfg.retouch_depth_mm), cal,
                           tilt_deg=tilt)
        n += 1
        if again is not None:
            again.meta.update(contour_index=i, press_inward=p.meta["press_inward"])
            patches.append(again)
    return n


