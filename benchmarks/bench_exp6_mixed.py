"""Experiment 6 in simulation: a mixed-material scene with near-duplicates and an unknown fragment.

Database: the fragments of five objects, imaged face up when the set was indexed (visual mask) and
sampled by touch (fused contour). Two of the objects (colored and colorless crystal panes) share
their geometry seed and differ only in the fracture's jag amplitude: their fragments are
near-duplicates, like the paper's CF3 / CL3. The scene: 20 fragments dropped on the table (new
stable pose, possibly upside down, new yaw), one of them a plastic fragment that is not in the
database. Each is identified by visual retrieval with the paper's fallback; the fallback's
tactile material classifier is an oracle that is right with probability --classifier-accuracy, or, with
--classifier-card models/material/card.json, answers drawn from a trained classifier's held-out confusion
matrix (measured on rendered crops and simulated touches by `make models`; the classifier itself does not
run here: the scene has masks, not renders). Identified fragments are then reassembled per parent object
from their database contours (assembly planning) and compared with the ground truth. At indexing every
database fragment also gets side presses on its fracture faces (simworld.face_presses), stored with
reassembly.face_store in the database file; the visual-tactile assembly runs again with the stored face
patches (visual_tactile_faces). Retrieval never reads them.

A second, 100-fragment scene measures scale: time per query against a 100-fragment database and
time per pair (vision-only and visual-tactile contours).

Usage: python benchmarks/bench_exp6_mixed.py [--quick] [--seed S] [--no-faces] [--classifier-card CARD]
Writes benchmarks/results/exp6_mixed.json and exp6_mixed.png (``_quick`` with --quick, ``_seedS`` for
another seed than 6).
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import RESULTS, bootstrap_share, verification_summary, write_result  # noqa: E402

from core.materials import MATERIALS  # noqa: E402
from reassembly.assembly import assembly_errors, compute_pair_matches, plan_assembly  # noqa: E402
from reassembly.assembly_render import render_assembly  # noqa: E402
from reassembly.database import FragmentDB, FragmentRecord, SamplingInfo  # noqa: E402
from reassembly.face_match import touched_outline  # noqa: E402
from reassembly.face_store import EdgeProfile, FaceStore  # noqa: E402
from reassembly.geometry import invert_transform  # noqa: E402
from reassembly.matching import match_pair  # noqa: E402
from reassembly.retrieval import RetrievalConfig, Retriever  # noqa: E402
from reassembly.shape_align import AlignConfig  # noqa: E402
from simworld.face_presses import FacePressConfig, sample_face_presses  # noqa: E402
from simworld.scenes import (  # noqa: E402
    SimFragment,
    SimObject,
    TactileSampling,
    break_object,
    fused_contour,
    gt_pair_transform,
    pose_error,
    replace_on_table,
    sample_edge_profiles,
    true_neighbours,
    vision_contour,
)

PAPER = {"similar_look_case": {"top1": 0.5, "top3": 1.0, "mean_iou": 0.79, "fallback": "yes"},
         "unknown_fragment": {"top1": 0.0, "fallback": "yes"},
         "full_mixed_scene": {"top1": 0.85, "top3": 1.0, "mean_iou": 0.81, "fallback": "resolved"}}
ROT_TOL, TRANS_TOL = 2.0, 1.0
TWIN_SEED_OFFSET = 1000
# Contour resampling of the retrieval's Chamfer term. The default 160 points were calibrated on
# ~40 mm synthetic polygons; on 60-150 mm fragments they are 2-3 mm apart, and the Chamfer between
# two samplings of the *same* outline is then ~0.6 mm, under the rejection threshold. 480 points
# keep the spacing near 1 mm. Chosen from the fragment sizes, not tuned on the scene's scores.
RETRIEVAL = RetrievalConfig(align=AlignConfig(n_points=480))


def build_database_objects(seed: int, quick: bool, mpp: float) -> tuple[list[SimObject], SimObject]:
    """The five database objects (two near-duplicate twins) and the unknown object."""
    rng = np.random.default_rng([seed, 0])
    twin = seed + TWIN_SEED_OFFSET
    n = (3, 3) if quick else None
    objs = [break_object("GL", "pane", "glass", rng, pieces=n or (6, 6), mm_per_px=mpp)]
    if not quick:
        objs.append(break_object("AC", "dish", "acrylic", rng, pieces=(5, 5), mm_per_px=mpp))
    objs.append(break_object("CF", "pane", "colored_crystal", rng, pieces=n or (4, 4), mm_per_px=mpp,
                             geometry_seed=twin))
    objs.append(break_object("CL", "pane", "colorless_crystal", rng, pieces=n or (4, 4), mm_per_px=mpp,
                             geometry_seed=twin, jagged_scale=0.9))
    unknown = break_object("PL", "lid", "plastic", rng, pieces=(4, 4), mm_per_px=mpp)
    return objs, unknown


def insert(db: FragmentDB, frags: list[SimFragment], fused: dict | None = None) -> None:
    for f in frags:
        db.insert(FragmentRecord(f.id, f.mask, f.mm_per_px, f.material, f.parent,
                                 SamplingInfo("sim", "gelsight-mini-sim"),
                                 fused=None if fused is None else fused.get(f.id)))


def index_faces(db_path: Path, frags: dict[str, SimFragment], seed: int,
                cfg: FacePressConfig | None = None) -> dict[str, dict]:
    """Indexing stage (b): side presses on every database fragment's fracture faces, stored in the DB file.

    Each fragment gets its own seeded stream ([seed, 4, k], k its rank in sorted ids), so the presses
    neither shift the streams of the scene, the top presses or the classifier nor depend on the other
    fragments. Returns the per-fragment sampling report (coverage, grasps, rig seconds, press seconds).
    """
    cfg = cfg or FacePressConfig()
    reports: dict[str, dict] = {}
    with FaceStore(db_path) as fs:
        for k, fid in enumerate(sorted(frags)):
            f = frags[fid]
            contour = f.contour_mm(0.5)  # the frame of the stored mask (visual_contour_mm of record.mask)
            broken = f.fracture_flags(contour)
            rep: dict = {}
            t0 = time.perf_counter()
            patches = sample_face_presses(f, np.random.default_rng([seed, 4, k]), cfg, contour_mm=contour,
                                          broken=broken, report=rep)
            rep["press_seconds"] = time.perf_counter() - t0
            fs.put(fid, patches, EdgeProfile(contour, broken, touched_outline(contour, patches), rep))
            reports[fid] = rep
    return reports


def load_faces(db_path: Path, ids: list[str]) -> dict[str, list]:
    """The stored face patches of the given fragments, read back from the database file."""
    with FaceStore(db_path) as fs:
        return {i: fs.patches(i) for i in ids}


def card_confusion(path: Path) -> dict[str, Any]:
    """The held-out confusion matrix of a trained material classifier's card (``make models``), rows = truth."""
    try:
        held = json.loads(Path(path).read_text())["held_out"]
        cm, names = np.asarray(held["confusion"], float), list(held["class_names"])
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise SystemExit(f"error: --classifier-card {path}: not a material model card with held_out.confusion "
                         f"({type(e).__name__})") from None
    if sorted(names) != sorted(MATERIALS) or cm.shape != (len(names), len(names)):
        raise SystemExit(f"error: --classifier-card {path}: classes {names} are not the five materials")
    return {"card": str(path), "confusion": cm, "class_names": names, "label": held.get("label"),
            "held_out_accuracy": held.get("accuracy"), "rows_without_support": [
                n for n, row in zip(names, cm, strict=True) if row.sum() == 0]}


def material_answer(truth: str, rng: np.random.Generator, accuracy: float, card: dict[str, Any] | None) -> str:
    """What the fallback's classifier answers for a fragment of material ``truth`` (see ``identify_all``)."""
    if card is not None:
        row = card["confusion"][card["class_names"].index(truth)]
        p = row / row.sum() if row.sum() > 0 else np.full(len(row), 1.0 / len(row))
        return str(card["class_names"][int(rng.choice(len(row), p=p))])
    if rng.random() < accuracy:
        return truth
    return str(rng.choice([m for m in MATERIALS if m != truth]))


def identify_all(db: FragmentDB, scene: list[SimFragment], db_frags: dict[str, SimFragment],
                 rng: np.random.Generator, accuracy: float, card: dict[str, Any] | None = None) -> list[dict]:
    """Retrieval with fallback for every scene fragment; ground-truth bookkeeping per query.

    The fallback's classifier is an oracle right with probability ``accuracy``, or, with ``card``, draws each
    answer from the trained classifier's held-out confusion row of the true class (a class the test split
    never held is answered uniformly: nothing was measured for it)."""
    retr = Retriever(db, RETRIEVAL)
    rows = []
    for q in scene:
        calls = []

        def classify(q: SimFragment = q, calls: list = calls) -> str:
            calls.append(1)
            return material_answer(q.material, rng, accuracy, card)

        t0 = time.perf_counter()
        first = retr.query(q.mask, q.mm_per_px)
        t_first = time.perf_counter() - t0
        final = retr.identify(q.mask, q.mm_per_px, classify)
        known = q.id in db_frags
        ids = [c.id for c in first.candidates]
        row = {"id": q.id, "material": q.material, "known": known, "flipped_in_scene": q.flipped,
               "first_status": first.status, "first_top": ids[:3],
               "first_scores": [c.score for c in first.candidates[:3]],
               "top1": bool(ids[:1] == [q.id]), "top3": q.id in ids[:3], "fallback": bool(final.fallback_used),
               "final_status": final.status, "final_id": final.best.id if final.best else None,
               "query_ms": t_first * 1e3, "reason": final.reason}
        row["final_correct"] = (row["final_id"] == q.id) if known else final.status == "unknown"
        if known and first.candidates and ids[0] == q.id:
            c = first.candidates[0]
            row["top1_iou"] = c.iou
            T_true = invert_transform(db_frags[q.id].gt_pose) @ q.gt_pose  # query mm -> database mm
            r, t = pose_error(c.transform, T_true, q)
            row.update(retrieval_rot_err_deg=r, retrieval_trans_err_mm=t)
        rows.append(row)
    return rows


def _share(rows: list[dict], key: str) -> float | None:
    return float(np.mean([r[key] for r in rows])) if rows else None


def retrieval_summary(rows: list[dict]) -> dict:
    known = [r for r in rows if r["known"]]
    twins = [r for r in known if r["id"].startswith(("CF", "CL"))]
    unknown = [r for r in rows if not r["known"]]
    ious = [r["top1_iou"] for r in known if "top1_iou" in r]

    def block(rs: list[dict]) -> dict:
        iou = [r["top1_iou"] for r in rs if "top1_iou" in r]
        return {"n": len(rs), "top1": _share(rs, "top1"), "top3": _share(rs, "top3"),
                "mean_iou_top1": float(np.mean(iou)) if iou else None, "fallback_rate": _share(rs, "fallback"),
                "final_correct": _share(rs, "final_correct")}

    return {
        "full_mixed_scene": {**block(known), "n_queries": len(rows),
                             "fallback_fired": int(sum(r["fallback"] for r in rows)),
                             "final_correct_all_queries": _share(rows, "final_correct")},
        "similar_look_case": block(twins),
        "unknown_fragment": {"n": len(unknown), "reported_unknown": _share(unknown, "final_correct"),
                             "fallback_rate": _share(unknown, "fallback"),
                             "first_status": [r["first_status"] for r in unknown],
                             "final_status": [r["final_status"] for r in unknown]},
        "known_reported_unknown": int(sum(r["final_status"] == "unknown" for r in known)),
        "mean_iou_top1_known": float(np.mean(ious)) if ious else None,
        "retrieval_transform_within_1mm_2deg": _share(
            [{"ok": r["retrieval_rot_err_deg"] <= ROT_TOL and r["retrieval_trans_err_mm"] <= TRANS_TOL}
             for r in known if "retrieval_rot_err_deg" in r], "ok"),
        "query_ms_mean": float(np.mean([r["query_ms"] for r in rows])),
    }


def assemble(rows: list[dict], db_frags: dict[str, SimFragment], contours: dict, use: dict | None,
             png: Path | None, faces: dict | None = None) -> dict:
    """Plan the assembly of every identified fragment, grouped by its database parent object.

    ``faces``: stored face patches per database fragment (the face term of the pair score).
    Placed = a known scene fragment identified as itself and placed within 1 mm / 2 deg.
    """
    ident = [r["final_id"] for r in rows if r["final_id"] is not None]
    ids = sorted(set(ident))
    frs = {i: contours[i] for i in ids}
    parents = {i: db_frags[i].parent for i in ids}
    fr_use = None if use is None else {i: use[i] for i in ids}
    fr_faces = None if faces is None else {i: faces[i] for i in ids if i in faces}
    t0 = time.perf_counter()
    pairs = compute_pair_matches(frs, parents, None, fr_use, fr_faces)
    t_pairs = time.perf_counter() - t0
    plan = plan_assembly(frs, pairs, parents, None, fr_use)
    gt = {i: db_frags[i].gt_pose for i in ids}
    errs: dict[str, tuple[float, float]] = {}
    for a in plan.assemblies:
        errs.update(assembly_errors(a, gt, frs))
    known = [r for r in rows if r["known"]]

    def placed(r: dict) -> bool:
        return (r["final_id"] == r["id"] and r["id"] in errs
                and errs[r["id"]][0] <= ROT_TOL and errs[r["id"]][1] <= TRANS_TOL)

    per_object: dict[str, list[int]] = {}
    for r in known:
        c = per_object.setdefault(db_frags[r["id"]].parent, [0, 0])
        c[0] += int(placed(r))
        c[1] += 1
    within = sum(c[0] for c in per_object.values())
    # Pairs that really touch in the intact object (among the identified fragments): is the matcher's
    # transform for them within 1 mm / 2 deg?
    by_parent: dict[str, list[SimFragment]] = {}
    for i in ids:
        by_parent.setdefault(parents[i], []).append(db_frags[i])
    neighbours = {p for fs in by_parent.values() for p in true_neighbours(fs)}
    right = {}
    for a, b in sorted(neighbours):
        m = pairs.get((a, b))
        if m is None:
            continue
        r, t = pose_error(m.transform, gt_pair_transform(db_frags[a], db_frags[b]), db_frags[b])
        right[f"{a}-{b}"] = bool(m.accepted and r <= ROT_TOL and t <= TRANS_TOL)
    if png is not None:
        render_assembly(plan, frs, png, gt)
    return {"n_identified": len(ids), "n_pairs": len(pairs), "seconds_per_pair": t_pairs / max(len(pairs), 1),
            "n_with_faces": None if fr_faces is None else sum(1 for v in fr_faces.values() if v),
            "placed_within_1mm_2deg": within / max(len(known), 1),
            "placed_pieces": f"{within} of {len(known)}",
            "placed_ci95_bootstrap_objects": bootstrap_share({k: (c[0], c[1]) for k, c in per_object.items()},
                                                        np.random.default_rng(1)),
            "placed_per_object": {k: f"{c[0]} of {c[1]}" for k, c in sorted(per_object.items())},
            "true_pairs": len(right),
            "true_pairs_correct_transform": float(np.mean(list(right.values()))) if right else None,
            "true_pair_correct": right,
            "placements_on_consistent_loops": verification_summary(plan.assemblies, errs, ROT_TOL, TRANS_TOL),
            "assemblies": [{"parent": a.parent_object, "anchor": a.anchor, "n": len(a.placements)}
                           for a in plan.assemblies],
            "unplaced": plan.unplaced,
            "placement_errors": {k: {"rot_deg": r, "trans_mm": t} for k, (r, t) in errs.items()}}


def scale_scene(seed: int, n_target: int, mpp: float, n_pairs: int) -> dict:
    """A database of ~n_target fragments from many objects: time per query and per pair."""
    rng = np.random.default_rng([seed, 7])
    kinds = ("pane", "dish", "lid")
    frags: list[SimFragment] = []
    k = 0
    while len(frags) < n_target:
        obj = break_object(f"S{k}", kinds[k % 3], MATERIALS[k % 5], rng, pieces=(6, 9), mm_per_px=mpp)
        frags += obj.fragments
        k += 1
    frags = frags[:n_target]
    db = FragmentDB(":memory:")
    t0 = time.perf_counter()
    insert(db, frags)
    t_insert = (time.perf_counter() - t0) / len(frags)
    retr = Retriever(db, RETRIEVAL)
    qrng = np.random.default_rng([seed, 8])
    times, top1 = [], []
    for f in frags:
        q = replace_on_table(f, qrng)
        t = time.perf_counter()
        res = retr.query(q.mask, q.mm_per_px)
        times.append(time.perf_counter() - t)
        top1.append(bool(res.candidates and res.candidates[0].id == f.id))
    pair_t = []
    by_parent: dict[str, list[SimFragment]] = {}
    for f in frags:
        by_parent.setdefault(f.parent, []).append(f)
    todo = [(a, b) for fs in by_parent.values() for i, a in enumerate(fs) for b in fs[i + 1:]][:n_pairs]
    cont = {f.id: vision_contour(f) for f in frags}
    for a, b in todo:
        t = time.perf_counter()
        match_pair(cont[a.id][0], cont[b.id][0], None, cont[a.id][1], cont[b.id][1])
        pair_t.append(time.perf_counter() - t)
    return {"n_fragments": len(frags), "n_objects": k, "insert_ms_per_fragment": t_insert * 1e3,
            "query_ms_mean": float(np.mean(times) * 1e3), "query_ms_p95": float(np.percentile(times, 95) * 1e3),
            "top1": float(np.mean(top1)), "vision_pair_ms_mean": float(np.mean(pair_t) * 1e3) if pair_t else None,
            "n_pairs_timed": len(pair_t)}


def _sampling_summary(reports: dict[str, dict]) -> dict:
    """Edge coverage and cost of the side presses, over the database fragments."""
    cov = [r["measured_coverage"] for r in reports.values()]
    return {"n_fragments": len(reports), "frames": int(sum(r["frames"] for r in reports.values())),
            "measured_coverage_mean": float(np.mean(cov)) if cov else None,
            "fragments_at_80pct": float(np.mean([c >= 0.8 for c in cov])) if cov else None,
            "rig_seconds_per_fragment": float(np.mean([r["rig_seconds"] for r in reports.values()])) if cov else None,
            "press_seconds_per_fragment": float(np.mean([r["press_seconds"] for r in reports.values()]))
            if cov else None}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="10-fragment scene, vision-only assembly, 30-fragment scale")
    ap.add_argument("--seed", type=int, default=6)
    ap.add_argument("--mm-per-px", type=float, default=0.25)
    ap.add_argument("--classifier-accuracy", type=float, default=0.95)
    ap.add_argument("--classifier-card", type=Path, default=None,
                    help="a trained material classifier's card.json (make models): draw the fallback's answers "
                         "from its held-out confusion matrix instead of the fixed-accuracy oracle")
    ap.add_argument("--no-faces", action="store_true",
                    help="skip the side presses on the fracture faces and the assembly run that uses them")
    args = ap.parse_args(argv)
    card = card_confusion(args.classifier_card) if args.classifier_card else None
    name = "exp6_mixed_quick" if args.quick else "exp6_mixed" + (f"_seed{args.seed}" if args.seed != 6 else "")
    name += "_card" if card is not None else ""
    with_faces = not (args.quick or args.no_faces)  # --quick has no touch at all (vision-only assembly)
    t_start = time.perf_counter()
    objs, unknown_obj = build_database_objects(args.seed, args.quick, args.mm_per_px)
    db_frags = {f.id: f for o in objs for f in o.fragments}
    srng = np.random.default_rng([args.seed, 1])
    # Scene: every database fragment dropped again, plus one fragment of the unknown object.
    scene = [replace_on_table(f, srng) for f in db_frags.values()] + [replace_on_table(unknown_obj.fragments[0], srng)]
    order = srng.permutation(len(scene))
    scene = [scene[i] for i in order]
    # Indexing: touch sampling of every database fragment (visual-tactile contours), unless --quick.
    t0 = time.perf_counter()
    trng = np.random.default_rng([args.seed, 2])
    if args.quick:
        fused = None
    else:
        fused = {i: fused_contour(f, sample_edge_profiles(f, trng, TactileSampling())) for i, f in db_frags.items()}
    t_index = time.perf_counter() - t0
    vis = {i: vision_contour(f) for i, f in db_frags.items()}
    RESULTS.mkdir(parents=True, exist_ok=True)
    assembly = {}
    # The database lives in a file (the face store shares FragmentDB's SQLite file); a scratch folder,
    # removed afterwards, so nothing of a stopped run is left behind.
    with tempfile.TemporaryDirectory(prefix="exp6_db_") as tmp:
        db_path = Path(tmp) / "fragments.sqlite"
        db = FragmentDB(db_path)
        insert(db, list(db_frags.values()), fused)
        side, t_side = None, 0.0
        if with_faces:
            t0 = time.perf_counter()
            side = index_faces(db_path, db_frags, args.seed)
            t_side = time.perf_counter() - t0
        rows = identify_all(db, scene, db_frags, np.random.default_rng([args.seed, 3]), args.classifier_accuracy,
                            card)
        faces = None
        if with_faces:
            faces = load_faces(db_path, sorted({r["final_id"] for r in rows if r["final_id"] is not None}))
        db.close()
    summary = retrieval_summary(rows)
    if fused is not None:
        # Ground-truth broken-outline labels on the fused contours, as for the vision-only run.
        fused_use = {i: db_frags[i].fracture_flags(c.points_mm) for i, c in fused.items()}
        assembly["visual_tactile"] = assemble(rows, db_frags, fused, fused_use,
                                              None if faces is not None else RESULTS / f"{name}.png")
        if faces is not None:  # the same contours and labels, plus the stored face patches (the picture)
            assembly["visual_tactile_faces"] = assemble(rows, db_frags, fused, fused_use, RESULTS / f"{name}.png",
                                                        faces)
    assembly["vision_only"] = assemble(rows, db_frags, {i: v[0] for i, v in vis.items()},
                                       {i: v[1] for i, v in vis.items()},
                                       RESULTS / f"{name}.png" if fused is None else None)
    scale = scale_scene(args.seed, 30 if args.quick else 100, args.mm_per_px, 10 if args.quick else 40)
    figures = {
        "seed": args.seed, "quick": args.quick, "mm_per_px": args.mm_per_px,
        "classifier_accuracy": None if card is not None else args.classifier_accuracy,
        "classifier": {"source": "oracle", "accuracy": args.classifier_accuracy} if card is None else {
            "source": "trained classifier's held-out confusion", **{k: v for k, v in card.items() if k != "confusion"},
            "confusion": card["confusion"].tolist()},
        "paper": PAPER,
        "scene": {"n_fragments": len(scene), "objects": {o.name: {"kind": o.kind, "material": o.material,
                                                                  "n": len(o.fragments), **{
                                                                      k: o.meta[k] for k in ("geometry_seed",
                                                                                             "jagged_amplitude_m")}}
                                                         for o in objs},
                  "unknown": scene[0].id if not scene[0].id.startswith("PL") else scene[0].id,
                  "indexing_seconds": t_index, "side_press_seconds": t_side,
                  "edge_sampling": None if side is None else _sampling_summary(side)},
        "side_presses": None if side is None else side,
        "retrieval": summary, "assembly": assembly, "scale_100": scale, "queries": rows,
        "notes": ("Top-1/Top-3 are the first, vision-only query; final_correct is after the fallback. The "
                  "fallback's material classifier is an oracle with the given accuracy. Near-duplicates are "
                  "the CF/CL twins (same geometry seed, jag amplitude x0.9). visual_tactile_faces: the "
                  "visual_tactile run plus the face patches of side presses made at indexing and stored in the "
                  "database file (reassembly.face_store); retrieval never reads them."),
        "wall_seconds": time.perf_counter() - t_start,
    }
    figures["scene"]["unknown"] = [r["id"] for r in rows if not r["known"]]
    print(write_result(name, figures))
    f = summary["full_mixed_scene"]
    print(f"full scene: top1 {f['top1']:.2f} top3 {f['top3']:.2f} mean IoU {f['mean_iou_top1']:.3f} fallback "
          f"{f['fallback_fired']} final correct {f['final_correct_all_queries']:.2f}")
    print("similar:", summary["similar_look_case"], "\nunknown:", summary["unknown_fragment"])
    for k, a in assembly.items():
        print(k, "placed within 1 mm / 2 deg:", a["placed_pieces"], "CI95", a["placed_ci95_bootstrap_objects"],
              "pairs right", a["true_pairs_correct_transform"], "s/pair", round(a["seconds_per_pair"], 3),
              "unplaced", list(a["unplaced"]))
    print("scale:", scale)
    return 0


if __name__ == "__main__":
    sys.exit(main())
