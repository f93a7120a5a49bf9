"""Edge-sampling plan for the indexing stage: which side presses cover a fragment's broken outline.

The rig touches a fragment lying on the table with the two vertical gels of the AG-95's fingers
(paper section V, experiment 5 (b): "each fragment's fracture edge is sampled with the GelSight Mini
sensors"). A press of one gel at outline point p, pushed along the inward normal n, touches the outline
points inside the pad's footprint whose depth behind the first-touched point is less than the press
depth: a straight edge is touched over the pad's whole width, a curved one over the chord where it stays
within the depth. The intact outline needs no touch (the camera's rim circle and the paper's matching do
not use it), so the plan covers the broken outline only.

``plan_edge_sampling`` chooses presses greedily (largest new broken length first) until the covered share
reaches ``target_coverage`` or no candidate adds ``min_gain_mm``. Presses are then paired into grasps:
the two fingers close along one chord, so a press whose antipode on the outline is another chosen press
(normals opposed within ``antipodal_deg``, chord shorter than the gripper stroke) shares its grasp.
The rig time assumes ``seconds_per_grasp`` for approach, close, read two frames, open and retreat.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from reassembly import _validate as v
from reassembly.geometry import tangents_and_inward_normals, vertex_lengths


@dataclass(frozen=True)
class EdgeSamplingConfig:
    pad_width_mm: float = 18.6  # GelSight Mini sensing area along the edge (hardware/sim/world.py PAD_HALF_MM)
    press_depth_mm: float = 0.6  # the shallowest gel squeeze of the AG-95 at 20 % force, plus margin
    target_coverage: float = 0.95
    min_gain_mm: float = 0.5
    candidate_step_mm: float = 1.0
    antipodal_deg: float = 20.0
    stroke_mm: float = 95.0  # AG-95 opening
    seconds_per_grasp: float = 9.0  # move 0.3 m at 0.25 m/s, approach, close, two frames, open, retreat
    # The press direction: square to the chord of the outline over +/- this much (the rigid pad meets the
    # edge's high points across its width, not the local tangent of a jagged or noisy outline). 0: the
    # outline's local normal over +/- 2 vertices' spacing x 4, as before.
    normal_window_mm: float = 0.0

    def __post_init__(self) -> None:
        v.positive(self, "pad_width_mm", "press_depth_mm", "min_gain_mm", "candidate_step_mm", "antipodal_deg",
                   "stroke_mm", "seconds_per_grasp")
        v.unit_interval(self, "target_coverage")
        v.non_negative(self, "normal_window_mm")


@dataclass
class SidePressPlan:
    """Chosen presses (index into the contour, inward normal), their grasps and the coverage."""

    indices: list[int]
    normals: np.ndarray  # (P, 2) unit inward press directions
    grasps: list[tuple[int, int | None]]  # pairs of positions in ``indices`` (None: the other gel is not planned)
    touched: np.ndarray  # (N,) bool over the contour
    broken_length_mm: float
    covered_length_mm: float
    meta: dict = field(default_factory=dict)

    @property
    def coverage(self) -> float:
        return self.covered_length_mm / self.broken_length_mm if self.broken_length_mm > 0 else 1.0

    @property
    def rig_seconds(self) -> float:
        return float(self.meta.get("seconds_per_grasp", 0.0)) * len(self.grasps)

    def to_json(self) -> dict:
        return {"presses": len(self.indices), "grasps": len(self.grasps), "coverage": self.coverage,
                "broken_length_mm": self.broken_length_mm, "covered_length_mm": self.covered_length_mm,
                "rig_seconds": self.rig_seconds}


def press_footprint(contour: np.ndarray, i: int, inward: np.ndarray, cfg: EdgeSamplingConfig) -> np.ndarray:
    """Contour points a press at point ``i`` along ``inward`` touches (bool mask).

    The pad is the line through the outermost outline point of its window, perpendicular to ``inward``;
    a point is touched when it lies within the window and less than the press depth behind that line,
    and the outline between it and the press point stays in the window (the far side of a thin fragment
    is not touched through it).
    """
    n = np.asarray(inward, dtype=float) / np.linalg.norm(inward)
    t = np.array([n[1], -n[0]])
    rel = contour - contour[i]
    along, depth = rel @ t, rel @ n  # depth > 0: further inside
    in_window = np.abs(along) <= 0.5 * cfg.pad_width_mm
    # Only the run of the outline through i that stays in the window faces this pad.
    run = np.zeros(len(contour), dtype=bool)
    run[i] = True
    for step in (1, -1):
        k = (i + step) % len(contour)
        while in_window[k] and not run[k]:
            run[k] = True
            k = (k + step) % len(contour)
    first = depth[run].min()
    return run & (depth - first <= cfg.press_depth_mm)


def plan_edge_sampling(contour_mm: np.ndarray, broken: np.ndarray, config: EdgeSamplingConfig | None = None,
                       spacing_mm: float | None = None) -> SidePressPlan:
    """Presses covering ``broken`` (bool per point of the closed CCW ``contour_mm``) and their grasps."""
    cfg = config or EdgeSamplingConfig()
    pts, flags = v.outline_with_flags("plan_edge_sampling", contour_mm, broken)
    length = vertex_lengths(pts)
    total = float(length[flags].sum())
    spacing = float(np.median(np.linalg.norm(np.roll(pts, -1, axis=0) - pts, axis=1)))  # typical vertex spacing
    window = 4
    if cfg.normal_window_mm > 0:
        window = min(max(int(round(cfg.normal_window_mm / max(spacing, 1e-9))), 4), max(len(pts) // 4, 1))
    _, inward = tangents_and_inward_normals(pts, window=window)
    touched = np.zeros(len(pts), dtype=bool)
    chosen: list[int] = []
    stride = max(int(round(cfg.candidate_step_mm / max(spacing, 1e-9))), 1)
    cands = np.flatnonzero(flags)[::stride]
    foot = {int(i): press_footprint(pts, int(i), inward[i], cfg) for i in cands}
    while total > 0 and length[touched & flags].sum() < cfg.target_coverage * total:
        gains = {i: float(length[m & flags & ~touched].sum()) for i, m in foot.items()}
        if not gains:
            break
        i = max(gains, key=gains.get)
        if gains[i] < cfg.min_gain_mm:
            break
        chosen.append(i)
        touched |= foot.pop(i)
    chosen.sort()
    normals = inward[chosen] if chosen else np.zeros((0, 2))
    grasps = _pair_grasps(pts, chosen, normals, cfg)
    return SidePressPlan(chosen, normals, grasps, touched, total, float(length[touched & flags].sum()),
                         {"seconds_per_grasp": cfg.seconds_per_grasp})


def _pair_grasps(pts: np.ndarray, chosen: list[int], normals: np.ndarray,
                 cfg: EdgeSamplingConfig) -> list[tuple[int, int | None]]:
    """Greedy pairing of presses whose normals oppose and whose chord fits the stroke."""
    cos_tol = np.cos(np.radians(cfg.antipodal_deg))
    free = set(range(len(chosen)))
    pairs: list[tuple[float, int, int]] = []
    for a in range(len(chosen)):
        for b in range(a + 1, len(chosen)):
            chord = pts[chosen[b]] - pts[chosen[a]]
            dist = float(np.linalg.norm(chord))
            if dist < 1e-6 or dist > cfg.stroke_mm or normals[a] @ normals[b] > -cos_tol:
                continue
            # Both gels close along the chord: it must run along both press directions.
            u = chord / dist
            if u @ normals[a] < cos_tol or -u @ normals[b] < cos_tol:
                continue
            pairs.append((float(normals[a] @ normals[b]), a, b))
    grasps: list[tuple[int, int | None]] = []
    for _, a, b in sorted(pairs):
        if a in free and b in free:
            grasps.append((a, b))
            free -= {a, b}
    grasps += [(a, None) for a in sorted(free)]
    return grasps
