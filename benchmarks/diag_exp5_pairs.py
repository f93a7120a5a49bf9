"""Why a mate pair of exp5 is matched at a wrong pose: a search miss or a score miss.

For each mate pair (>= 8 mm of shared break) of the chosen objects, the object is rebuilt from its own
streams exactly as ``bench_exp5_complete.py`` builds it, the pair is matched as the benchmark matches it, and
the true pose is refined and scored the same way (ICP from the truth, then S(T) with the face term). When the
refined truth scores above the pose the matcher returned, the search never reached it (a *search* miss);
when it scores below, the score prefers the wrong pose (a *score* miss).

    python benchmarks/diag_exp5_pairs.py --seed 5 --objects 15 --kinds dish,pane,lid [--only 3,7] [--noisy]

Writes benchmarks/results/diag_exp5_pairs_seed<S>.json (one row per mate pair) and prints the misses.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_exp5_complete import (  # noqa: E402
    MATE_MM,
    ROT_TOL,
    TRANS_TOL,
    build_object,
    degraded_fragments,
    degraded_fused,
    object_name,
)
from common import write_result  # noqa: E402

from reassembly.face_match import touched_outline  # noqa: E402
from reassembly.icp import icp_2d  # noqa: E402
from reassembly.matching.config import MatchConfig  # noqa: E402
from reassembly.matching.edgeset import edge_set_from_contour  # noqa: E402
from reassembly.matching.face import FaceEvidence  # noqa: E402
from reassembly.matching.flip import complement_gradients  # noqa: E402
from reassembly.matching.pairwise import _with_face, match_pair, score_transform  # noqa: E402
from reassembly.matching.rim import band_coverage, pair_rim  # noqa: E402
from simworld.face_presses import FacePressConfig  # noqa: E402
from simworld.scenes import TactileSampling, gt_pair_transform, pose_error, shared_outline_mm  # noqa: E402


def _keys(A, B, T: np.ndarray, faces: FaceEvidence | None, cfg: MatchConfig) -> dict:
    """The candidate's ranking values as the junction search computes them (S(T) x band coverage)."""
    sb = score_transform(A, B, T, cfg)
    bc = band_coverage(A, B, T, cfg.band_mm)
    sf = _with_face(sb, T, faces, cfg, A, B)
    return {"total": float(sf.total), "face": None if sf.face is None else float(sf.face), "band": float(bc),
            "key": float(sf.total * bc), "outline_key": float(sb.total * bc), "overlap": float(sb.overlap)}


def diagnose_pair(fa, fb, frag_a, frag_b, use_a, use_b, patches_a, patches_b, cfg: MatchConfig) -> dict:
    ev = FaceEvidence(patches_a, patches_b, propose_slide_mm=cfg.face_propose_slide_mm)
    m = match_pair(fa, fb, cfg, use_a, use_b, ev)
    G = gt_pair_transform(frag_a, frag_b)
    r, t = pose_error(m.transform, G, frag_b)
    a = complement_gradients(fa) if cfg.complementary else fa
    A, B = edge_set_from_contour(a, use_a), edge_set_from_contour(fb, use_b)
    if cfg.use_junctions and A.junctions and B.junctions:  # as match_edge_sets hands them to the junction search
        A, B = pair_rim(A, B, cfg)
    res = icp_2d(B.points, A.points, init=G, max_iter=cfg.icp_max_iter, max_dist=cfg.band_mm, trim_fraction=0.2)
    Gr = res.transform if res.n_inliers >= 3 else G
    rg, tg = pose_error(Gr, G, frag_b)
    found, truth = _keys(A, B, m.transform, ev, cfg), _keys(A, B, Gr, ev, cfg)
    fs = ev.score(G)  # the faces at the exact truth: did both sides press the shared wall where they meet?
    wall = _shared_wall(frag_a, frag_b, G)
    touched = [float(touched_outline(w, pt).mean()) if len(w) else 0.0
               for w, pt in ((wall[0], patches_a), (wall[1], patches_b))]
    return {"rot_err_deg": float(r), "trans_err_mm": float(t), "correct": bool(r <= ROT_TOL and t <= TRANS_TOL),
            "accepted": bool(m.accepted), "method": m.method, "found": found, "truth_refined": truth,
            "truth_refined_err": [float(rg), float(tg)],
            "miss": None if (r <= ROT_TOL and t <= TRANS_TOL) else
            ("search" if truth["key"] > found["key"] else "score"),
            "patches": [len(patches_a), len(patches_b)],
            "faces_at_truth": {"score": None if not np.isfinite(fs.score) else float(fs.score), "pairs": fs.n_pairs,
                               "overlap_mm2": float(fs.overlap_mm2)},
            # the share of the shared wall (as each fragment's outline has it) within 0.5 mm of a pressed column
            "wall_touched_share": touched}


def _shared_wall(frag_a, frag_b, G: np.ndarray, tol_mm: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The points of A's and of B's outline (own frames) that lie within ``tol_mm`` of the other at the truth."""
    from scipy.spatial import cKDTree

    from reassembly.geometry import apply_transform, invert_transform

    ca, cb = frag_a.contour_mm(0.5), frag_b.contour_mm(0.5)
    cb_in_a = apply_transform(G, cb)
    da, _ = cKDTree(cb_in_a).query(ca)
    db, _ = cKDTree(apply_transform(invert_transform(G), ca)).query(cb)
    return ca[da <= tol_mm], cb[db <= tol_mm]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--objects", type=int, default=15)
    ap.add_argument("--kinds", default="dish,pane,lid")
    ap.add_argument("--only", default=None, help="comma list of object indices (default: all)")
    ap.add_argument("--noisy", action="store_true", help="the benchmark's degraded-mask pass")
    ap.add_argument("--mask-noise-mm", type=float, default=0.75, help="its boundary noise (the benchmark's default)")
    ap.add_argument("--mm-per-px", type=float, default=0.25)
    ap.add_argument("--name", default=None)
    a = ap.parse_args(argv)
    kinds = [k.strip() for k in a.kinds.split(",") if k.strip()]
    ks = range(a.objects) if a.only is None else [int(x) for x in a.only.split(",")]
    cfg = MatchConfig()
    rows = []
    for k in ks:
        name, material, kind = object_name(k, kinds)
        b = build_object(name, kind, material, a.seed, k, a.mm_per_px, (5, 5), TactileSampling(), FacePressConfig())
        frags = {f.id: f for f in b.obj.fragments}
        fused, use = b.fused, b.fused_use
        if a.noisy:  # the benchmark's degraded pass, from its stream [seed, k, 99]
            degraded, tol = degraded_fragments(b.obj, a.mask_noise_mm / a.mm_per_px,
                                               np.random.default_rng([a.seed, k, 99]))
            fused, use = degraded_fused(degraded, b.profiles, tol)
        shared = shared_outline_mm(b.obj.fragments)
        for (ia, ib), mm in sorted(shared.items()):
            if mm < MATE_MM:
                continue
            row = diagnose_pair(fused[ia], fused[ib], frags[ia], frags[ib], use[ia], use[ib], b.faces[ia],
                                b.faces[ib], cfg)
            row.update(object=name, k=k, a=ia, b=ib, shared_mm=mm)
            rows.append(row)
            if row["miss"]:
                print(f"{name} {ia}-{ib} ({mm:.0f} mm): {row['miss']} miss, {row['rot_err_deg']:.2f} deg "
                      f"{row['trans_err_mm']:.2f} mm; key found {row['found']['key']:.3f} "
                      f"(face {row['found']['face']}) "
                      f"truth {row['truth_refined']['key']:.3f} (face {row['truth_refined']['face']})", flush=True)
    misses = [r for r in rows if r["miss"]]
    figures = {"seed": a.seed, "objects": list(ks), "kinds": kinds, "noisy": a.noisy, "mates": len(rows),
               "right": len(rows) - len(misses), "search_misses": sum(r["miss"] == "search" for r in misses),
               "score_misses": sum(r["miss"] == "score" for r in misses), "rows": rows}
    out = write_result(a.name or f"diag_exp5_pairs_seed{a.seed}{'_noisy' if a.noisy else ''}", figures)
    print(f"{len(rows)} mates, {len(misses)} at a wrong pose: {figures['search_misses']} search, "
          f"{figures['score_misses']} score; wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
