"""Stage 1 of the paper's protocol on the simulated rig: image every fragment, touch its fracture edges
with planned side presses, and store what was measured (paper section V, experiment 5 (a)-(b)).

Each fragment of the sim rig's table (the generator's meshes, ``hardware.sim.scene``) is laid at the
indexing station: face up as it lay in the intact object (the most stable resting pose within 30 deg of
it), at a seeded yaw. There

* it is imaged top down at ``mm_per_px`` (the silhouette of the true mesh; ``mask_noise_mm`` > 0
  degrades it with exp5's smooth boundary noise, ``simworld.scenes.degrade_mask``);
* its broken outline is planned with ``reassembly.edge_sampling.plan_edge_sampling`` and pressed with
  simulated side presses (``simworld.face_presses.sample_face_presses``: the GelSight simulator on the
  mesh, the fracture faces carrying the object's relief, frames reconstructed like real ones, the
  robot's press-pose error in the poses it keeps);
* the mask goes into ``FragmentDB`` and the face patches and the edge profile (outline, broken and
  touched points, coverage, grasps, rig seconds) into ``reassembly.face_store``, all in the frame of
  the stored mask (mm, pixel (0, 0) at the origin).

Assumptions, stated in the report: the broken outline the presses are planned over comes from the
simulator's per-face fracture labels (the PLY's ``fractured`` property; a real rig would have to tell
broken from intact edge itself); the relief is the model of ``datagen.geometry.relief`` (amplitude per
material, not a measurement); materials and parent objects are recorded as the generator has them.
"""

from __future__ import annotations

import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hardware.sim.scene import SimScene


@dataclass
class IndexConfig:
    mm_per_px: float = 0.25  # the indexing image's scale (exp5's)
    mask_noise_mm: float = 0.0  # boundary noise of the indexing image (0: exact silhouette)
    presses: Any = None  # simworld.face_presses.FacePressConfig (None: its defaults)
    fuse_touch: bool = True  # store the outline with its broken part moved onto the touched edge
    # Press the intact outline too and fuse it like the broken one. The paper samples fracture edges only;
    # but a stored outline that is exact on its broken part and carries the index image's error on its rim
    # misplaces every piece aligned to it (demo, 0.75 mm noise: alignment to the record 0.39-1.05 mm).
    # The rim's patches correct the outline only: they never enter the face store or the face term.
    # "auto": only when the index image's error (mask noise, or half a pixel) exceeds a press's pose error
    # (TouchOutlineConfig.touch_sigma_mm, 0.3 mm): on an exact 0.25 mm/px silhouette the fusion would move
    # the rim by 15 % of the press error and cost a grasp per ~25 mm of rim for nothing.
    press_intact: bool | str = "auto"
    # Register the presses to each other where they overlap (reassembly.press_stitching) before they redraw the
    # outline and go into the face store. Off by default: on demo tuning seeds 100-109 (0.75 mm noise) it took
    # the presses' error across the edge from 0.315 to 0.197 mm sd (seed 100) and the stored outline's p90 error
    # from 0.47 to 0.40 mm, but placed 27 of 33 either way (session 13; redrawing the outline with the corrected
    # presses while storing the uncorrected ones placed 23).
    stitch_presses: bool = False
    # Which draw of the fracture faces' relief (0: the scene's own). The relief is part of the simulated world,
    # not of the scene file; other draws measure how much a figure owes to one draw (demo --index-relief-draw).
    relief_draw: int = 0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.mm_per_px) and self.mm_per_px > 0):
            raise ValueError(f"IndexConfig.mm_per_px: must be a finite number > 0, got {self.mm_per_px!r}")
        if not (np.isfinite(self.mask_noise_mm) and self.mask_noise_mm >= 0):
            raise ValueError(f"IndexConfig.mask_noise_mm: must be a finite number >= 0, got {self.mask_noise_mm!r}")
        if isinstance(self.relief_draw, bool) or not isinstance(self.relief_draw, int) or self.relief_draw < 0:
            raise ValueError(f"IndexConfig.relief_draw: must be an integer >= 0, got {self.relief_draw!r}")
        if not isinstance(self.stitch_presses, bool):
            raise ValueError(f"IndexConfig.stitch_presses: must be true or false, got {self.stitch_presses!r}")
        if self.press_intact not in (True, False, "auto", "press", "image"):
            raise ValueError(f"IndexConfig.press_intact: must be true, false, 'auto', 'press' or 'image', got "
                             f"{self.press_intact!r}")

    @property
    def vision_sigma_mm(self) -> float:
        """The index image's outline error: its mask noise, at least half a pixel."""
        return max(self.mask_noise_mm, 0.5 * self.mm_per_px)

    @property
    def press_model(self) -> Any:
        """``presses`` resolved: the simworld.face_presses.FacePressConfig the stage presses with."""
        from simworld.face_presses import FacePressConfig

        return self.presses or FacePressConfig()

    @property
    def touch_sigma_mm(self) -> float:
        """A press's outline error as the fusion weighs it: the press model's pose error (0.3 mm by default,
        ``TouchOutlineConfig.touch_sigma_mm``), at least the gel's own 0.05 mm."""
        return max(float(self.press_model.pose_noise_mm), 0.05)

    def presses_intact(self) -> bool:
        """Whether the intact outline is pressed (``press_intact`` resolved)."""
        if self.press_intact == "auto":
            return self.vision_sigma_mm > self.touch_sigma_mm
        return self.press_intact in (True, "press")


@dataclass
class IndexedFragment:
    """One fragment as stage 1 left it: the benchmark-world fragment (index pose) and what was stored."""

    id: str
    frag: Any  # simworld.scenes.SimFragment at the indexing station
    contour_mm: np.ndarray  # stored outline (mask frame)
    broken: np.ndarray
    touched: np.ndarray
    patches: list[Any]
    report: dict[str, Any] = field(default_factory=dict)


def relief_seed(scene: SimScene, object_id: str | None, draw: int = 0) -> int:
    """The seed of an object's relief field: from the scene's own seed (its stem for a scene without one) and
    the object, never from where the scene lies. Until session 14 it hashed the folder's path, so a copied or
    regenerated scene got other faces (demo report seeds, 0.75 mm noise: 4 of 19 placed in one folder, 9 in
    another, the scenes identical byte for byte)."""
    key = f"{scene.seed if scene.seed is not None else scene.stem}/{object_id}"
    return zlib.crc32((key if draw == 0 else f"{key}/draw{draw}").encode())


def _relief(scene: SimScene, object_id: str | None, material: str | None, draw: int = 0) -> Any:
    """The object's fracture-face relief (one field per object: mates get complementary faces)."""
    from datagen.geometry.relief import RELIEF_AMPLITUDE_MM, FaceRelief

    if material not in RELIEF_AMPLITUDE_MM:
        raise ValueError(f"indexing: fragment material {material!r} has no relief amplitude "
                         f"(known: {', '.join(sorted(RELIEF_AMPLITUDE_MM))})")
    return FaceRelief.random(RELIEF_AMPLITUDE_MM[material], np.random.default_rng(relief_seed(scene, object_id, draw)))


def index_pose_fragment(scene: SimScene, fid: str, rng: np.random.Generator, cfg: IndexConfig,
                        relief: Any) -> Any:
    """The generator's fragment ``fid`` laid at the indexing station, as a ``simworld.scenes.SimFragment``.

    ``gt_pose`` maps its stored-mask mm to the intact object's mm (a 2D fit of the vertices: exact for a
    piece lying flat as it lay in the object)."""
    import trimesh

    from datagen.tactile_io import load_fragment_mesh
    from hardware.sim.oracle import rigid_fit_2d
    from simworld.scenes import SimFragment, degrade_mask, place_fragment, render_silhouette

    f = scene.fragments[fid]
    mesh, labels = load_fragment_mesh(scene.root / "meshes" / f"{fid}.ply")
    if labels is None or not labels.any():
        raise ValueError(f"indexing: {fid}'s mesh has no per-face 'fractured' labels; the edge-sampling plan "
                         "needs them (regenerate the scene with this generator)")
    placed = place_fragment(mesh, f.to_parent, rng, cfg.mm_per_px, "upright")
    table: trimesh.Trimesh = placed["table"]
    v_mm = np.asarray(table.vertices) * 1000.0
    mask, offset = render_silhouette(v_mm, table.faces, cfg.mm_per_px)
    fmask = render_silhouette(v_mm, np.asarray(table.faces)[labels], cfg.mm_per_px, offset_mm=offset,
                              shape=mask.shape)[0]
    if cfg.mask_noise_mm > 0:
        mask = degrade_mask(mask, rng, cfg.mask_noise_mm / cfg.mm_per_px)
    obj_mm = trimesh.transform_points(mesh.vertices, f.to_parent)[:, :2] * 1000.0
    gt = rigid_fit_2d(v_mm[:, :2] - offset, obj_mm)
    meta = {"n_faces": len(table.faces), "table_to_object": f.to_parent @ np.linalg.inv(placed["pose"]),
            "fractured_faces": labels, "relief": relief}
    flipped = bool((placed["pose"][:3, :3] @ f.to_parent[:3, :3].T)[2, 2] < 0)
    return SimFragment(fid, str(f.object_id), str(f.material), "generator", False, table, mask, fmask,
                       cfg.mm_per_px, offset, gt, flipped, placed["tilt_deg"], 0.0, meta)


def press_intact_outline(frag: Any, contour: np.ndarray, broken: np.ndarray, rng: np.random.Generator,
                         presses: Any, touch_tol_mm: float, rep: dict[str, Any]) -> list[Any]:
    """Side presses planned over the intact part of ``contour`` (the same planner and press model as the broken
    edge's); ``rep`` gains their presses, grasps, coverage and rig seconds under ``intact_*``, and its
    ``rig_seconds`` the extra time. ``rng`` is a child of the index stage's generator, so turning this on
    leaves every other draw of the stage (masks, broken-edge presses, yaws) as it was."""
    from simworld.face_presses import sample_face_presses

    intact = ~np.asarray(broken, dtype=bool)
    if not intact.any():
        rep.update(intact_presses=0, intact_grasps=0, intact_coverage=None, intact_rig_seconds=0.0)
        return []
    sub: dict[str, Any] = {}
    rim = sample_face_presses(frag, rng, presses, contour_mm=contour, broken=intact, report=sub,
                              touch_tol_mm=touch_tol_mm)
    rep.update(intact_presses=sub["presses"] + sub["retouch_presses"] + sub["tilted_presses"],
               intact_grasps=sub["grasps"], intact_coverage=round(float(sub["measured_coverage"]), 4),
               intact_rig_seconds=sub["rig_seconds"])
    rep["rig_seconds"] = rep.get("rig_seconds", 0.0) + sub["rig_seconds"]
    return rim


def index_scene(scene: SimScene, db_path: str | Path, rng: np.random.Generator,
                cfg: IndexConfig | None = None) -> list[IndexedFragment]:
    """Stage 1 over every fragment of ``scene``; records go into the FragmentDB at ``db_path``.

    Each fragment's rows are written only once its presses are done (FragmentDB.insert and
    FaceStore.put are one transaction each), so a stopped run leaves no half-indexed fragment."""
    from reassembly.database import FragmentDB, FragmentRecord, SamplingInfo
    from reassembly.face_match import touched_outline
    from reassembly.face_store import EdgeProfile, FaceStore
    from reassembly.touch_outline import TouchOutlineConfig, fuse_touched_edge
    from simworld.face_presses import sample_face_presses

    cfg = cfg or IndexConfig()
    presses = cfg.press_model
    press_rim = cfg.presses_intact()
    reliefs: dict[str | None, Any] = {}
    out = []
    with FragmentDB(db_path) as db:
        pass  # creates the file and FragmentDB's tables before FaceStore opens it
    for fid in sorted(scene.fragments):
        f = scene.fragments[fid]
        if f.object_id not in reliefs:
            reliefs[f.object_id] = _relief(scene, f.object_id, f.material, cfg.relief_draw)
        t = time.perf_counter()
        frag = index_pose_fragment(scene, fid, rng, cfg, reliefs[f.object_id])
        contour = frag.contour_mm(0.5)
        # exp5's tolerance for labelling a noisy outline against the true broken faces.
        tol = 2 + int(np.ceil(2 * cfg.mask_noise_mm / cfg.mm_per_px))
        broken = frag.fracture_flags(contour, tol)
        rep: dict[str, Any] = {}
        # A touched edge point lies up to the mask noise off the stored outline.
        touch_tol = 0.5 + cfg.mask_noise_mm
        patches = sample_face_presses(frag, rng, presses, contour_mm=contour, broken=broken, report=rep,
                                      touch_tol_mm=touch_tol)
        rim_patches = press_intact_outline(frag, contour, broken, rng.spawn(1)[0], presses, touch_tol, rep) \
            if press_rim else []
        vision_sigma = cfg.vision_sigma_mm
        sigma = np.full(len(contour), vision_sigma)
        if cfg.fuse_touch:  # the outline redrawn where the presses touched it (touch_outline.py)
            fused = np.ones_like(broken) if press_rim else broken
            tcfg = TouchOutlineConfig(vision_sigma_mm=vision_sigma, touch_sigma_mm=cfg.touch_sigma_mm)
            used = patches + rim_patches
            if cfg.stitch_presses and used:
                from reassembly.press_stitching import stitch_presses

                st = stitch_presses(used)
                used, patches = st.patches, st.patches[:len(patches)]  # the face store takes them corrected too
                rep["stitching"] = st.summary()
            contour, moved = fuse_touched_edge(contour, fused, used, tcfg)
            rep["outline_points_moved_by_touch"] = int(moved.sum())
            sigma[moved] = tcfg.fused_sigma_mm
        # Each stored point's expected error, for whoever aligns a later view to the record.
        rep["outline_sigma_mm"] = np.round(sigma, 3).tolist()
        touched = touched_outline(contour, patches, touch_tol)
        lo, hi = frag.mesh_table.bounds[:, 2]
        rep.update({"fragment": fid, "patches": len(patches), "seconds": round(time.perf_counter() - t, 2),
                    "thickness_mm": round(float(hi - lo) * 1000.0, 3),  # measured at the station (its depth camera)
                    "broken_points": int(broken.sum()), "touched_broken_points": int((touched & broken).sum())})
        profile = EdgeProfile(contour, broken, touched, rep)
        rep["measured_coverage"] = profile.coverage()  # of the stored outline, the same touch tolerance
        with FragmentDB(db_path) as db:
            if fid in db:
                raise ValueError(f"indexing: fragment {fid} is already in {db_path}; index into a fresh database")
            db.insert(FragmentRecord(fid, frag.mask.astype(np.uint8), cfg.mm_per_px, f.material, f.object_id,
                                     SamplingInfo(source="sim", sensor="GelSight Mini (simulated side presses)",
                                                  notes="demo stage 1: indexing image + edge sampling")))
        with FaceStore(db_path) as fs:
            fs.put(fid, patches, profile)
        out.append(IndexedFragment(fid, frag, contour, broken, touched, patches, rep))
    return out


def index_summary(indexed: list[IndexedFragment]) -> dict[str, Any]:
    """Per fragment coverage / grasps / rig seconds, and the totals."""
    rows = [{k: r.report.get(k) for k in ("fragment", "planned_coverage", "measured_coverage_first_pass",
                                          "measured_coverage", "presses", "retouch_presses", "grasps", "patches",
                                          "broken_length_mm", "rig_seconds", "seconds", "intact_coverage",
                                          "intact_grasps")} for r in indexed]
    for row, r in zip(rows, indexed, strict=True):  # for offline scoring only; nothing in the loop reads it
        row["sim_truth_index_to_object_mm"] = np.round(np.asarray(r.frag.gt_pose), 6).tolist()
    cov = [r["measured_coverage"] for r in rows if r["measured_coverage"] is not None]
    return {"fragments": rows, "mean_coverage": round(float(np.mean(cov)), 4) if cov else None,
            "min_coverage": round(float(np.min(cov)), 4) if cov else None,
            "fragments_at_80pct": int(sum(c >= 0.8 for c in cov)),
            "grasps": int(sum(r["grasps"] or 0 for r in rows)),
            "intact_grasps": int(sum(r["intact_grasps"] or 0 for r in rows)),
            "retouch_presses": int(sum(r["retouch_presses"] or 0 for r in rows)),
            "rig_seconds": round(float(sum(r["rig_seconds"] or 0.0 for r in rows)), 1),
            "note": "rig seconds at the plan's assumed 9 s per grasp (retouch presses counted as a grasp each); "
                    "broken outline from the simulator's fracture labels"}


def touched_arcs_panel(indexed: list[IndexedFragment], width: int, tile: int = 200) -> np.ndarray:
    """RGB panel, one tile per fragment in its index frame: intact outline grey, broken outline red where
    no press touched it, blue where one did; the measured coverage and grasps under each id."""
    import cv2

    per_row = max(width // tile, 1)
    rows = max(int(np.ceil(len(indexed) / per_row)), 1)
    img = np.full((rows * tile + 22, width, 3), 255, np.uint8)
    cv2.putText(img, "stage 1 edge sampling: touched (blue) / untouched broken (red) / intact (grey)", (6, 15),
                cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    for k, r in enumerate(indexed):
        x0, y0 = (k % per_row) * tile, 22 + (k // per_row) * tile
        c = r.contour_mm
        lo, hi = c.min(axis=0), c.max(axis=0)
        s = (tile - 40) / max(float(np.max(hi - lo)), 1e-6)
        px = np.round((c - (lo + hi) / 2) * s + [x0 + tile / 2, y0 + tile / 2 - 8]).astype(np.int32)
        px[:, 1] = 2 * (y0 + tile // 2 - 8) - px[:, 1]  # y up, as on the table
        for i in range(len(px)):
            j = (i + 1) % len(px)
            colour = (0, 90, 255) if r.touched[i] and r.broken[i] else (220, 30, 30) if r.broken[i] \
                else (170, 170, 170)
            cv2.line(img, tuple(px[i]), tuple(px[j]), colour, 3 if r.broken[i] else 1, cv2.LINE_AA)
        rep = r.report
        label = f"{r.id[-3:]}: {rep.get('measured_coverage', 0.0):.2f} cov, {rep.get('grasps', 0)} gr"
        cv2.putText(img, label, (x0 + 6, y0 + tile - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (0, 0, 0), 1, cv2.LINE_AA)
    return img


def render_touched_arcs(png: str | Path, indexed: list[IndexedFragment]) -> None:
    """Append ``touched_arcs_panel`` under the report picture at ``png`` (written atomically)."""
    import os

    import cv2

    top = cv2.imread(str(png))
    if top is None:
        raise FileNotFoundError(f"report picture {png} is missing")
    panel = cv2.cvtColor(touched_arcs_panel(indexed, top.shape[1]), cv2.COLOR_RGB2BGR)
    tmp = Path(png).with_suffix(".tmp.png")
    if not cv2.imwrite(str(tmp), np.vstack([top, panel])):
        raise OSError(f"cannot write {tmp}")
    os.replace(tmp, png)
