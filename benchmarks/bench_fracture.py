"""Fracture time per object (issue 17, target 2): this tree against an older commit and a plain
manifold3d Voronoi split, side by side in one run, with a stage profile.

    python benchmarks/bench_fracture.py [--repeats 3] [--cells 8 20] [--baseline-commit 4b86c1f]

Every object kind is broken with planar and with jagged cuts (``jagged_amplitude`` 0.8 mm, the
dataset default) at each cell count, through ``fracture_object`` (cells, fragments, frames,
shape classes and OBB filter: the whole call the pipeline makes). The older commit's
``datagen/`` is exported with ``git archive`` into a temp dir and run in its own process, so
no copy of old code lives in the tree. Each repeat runs baseline-commit and this tree one after
the other (min / median over repeats; the machine is shared). The baseline "plain" split is one
boolean per convex Voronoi cell (box trimmed by the bisector planes), on the same seeds.
The run also checks that both trees give the same fragments (label counts and classes exactly,
volumes and OBB extents to a relative 1e-9).

Writes benchmarks/results/fracture.json.
"""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import write_result  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
JAGGED = 0.0008  # conf/dataset.yaml fracture.jagged_amplitude
OBJECT_SEED, FRACTURE_SEED = 1, 2


def _fragment_summary(res: Any) -> list[list]:
    out = []
    for f in res.fragments:
        n_frac = int(f.fractured_faces.sum())
        out.append([float(f.volume), n_frac, int(len(f.fractured_faces) - n_frac), f.shape_class,
                    [float(e) for e in f.extents]])
    return out


# Volumes and OBB extents are compared to this relative tolerance: the boolean output's vertex
# order can change with the cutter's triangle layout, which moves sums and the hull's face order
# (trimesh's box search takes the first of near-equal face normals) by rounding only.
FLOAT_REL_TOL = 1e-9


def _same_fragments(old: list[list], new: list[list]) -> bool:
    """Same fragments: counts, label counts and classes exactly; volumes and extents to FLOAT_REL_TOL."""
    if len(old) != len(new):
        return False
    for (v0, f0, i0, c0, e0), (v1, f1, i1, c1, e1) in zip(old, new, strict=True):
        if (f0, i0, c0) != (f1, i1, c1):
            return False
        if not np.allclose([v1, *e1], [v0, *e0], rtol=FLOAT_REL_TOL, atol=0.0):
            return False
    return True


def _plain_voronoi(solid: Any, seeds: np.ndarray) -> list:
    """One boolean per convex Voronoi cell: the object's box trimmed by every bisector plane."""
    import manifold3d

    b = np.asarray(solid.bounding_box(), float)
    lo, hi = b[:3] - 1e-3, b[3:] + 1e-3
    box = manifold3d.Manifold.cube((hi - lo).tolist(), False).translate(lo.tolist())
    pieces = []
    for k in range(len(seeds)):
        others = np.delete(seeds, k, axis=0)
        normals = others - seeds[k]
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        d = np.einsum("ij,ij->i", 0.5 * (seeds[k] + others), normals)
        cell = box
        for n, dist in zip(normals.tolist(), d.tolist(), strict=True):
            cell = cell.trim_by_plane([-n[0], -n[1], -n[2]], -dist)
        pieces.extend((solid ^ cell).decompose())
    return [p for p in pieces if p.volume() > 0.0]


def _stage_profile(F: Any, L: Any, objs: dict, cells: int, amp: float) -> dict[str, float]:
    """Mean ms per object per stage, from wrappers around the module functions (not cProfile,
    whose overhead distorts the many small numpy calls)."""
    acc: dict[str, float] = {}
    # "mesh": the solid to a mesh (a Trimesh before, arrays now; the older name also counts the
    # seeds' one call per object); "frame": centroid and principal axes.
    mesh_fn = "mesh_arrays_with_origin" if hasattr(F, "mesh_arrays_with_origin") else "to_trimesh_with_origin"
    names = {"cells (seeds, cuts, booleans)": (F, "_complete"), "fragments total": (F, "_make_fragment"),
             "  shape class": (F, "classify_shape"), "  OBB extents": (F, "obb_extents"),
             "  mesh": (F, mesh_fn), "  frame": (F, "_local_frame")}
    saved = {}
    for label, (mod, name) in names.items():
        fn = getattr(mod, name)
        saved[(mod, name)] = fn

        def timed(*a: Any, _fn: Any = fn, _label: str = label, **k: Any) -> Any:
            t = time.perf_counter()
            try:
                return _fn(*a, **k)
            finally:
                acc[_label] = acc.get(_label, 0.0) + time.perf_counter() - t
        setattr(mod, name, timed)
    try:
        for obj in objs.values():
            cfg = F.FractureConfig(seed_count=(cells, cells), jagged_amplitude=amp)
            F.fracture_object(obj, cfg, np.random.default_rng(FRACTURE_SEED))
    finally:
        for (mod, name), fn in saved.items():
            setattr(mod, name, fn)
    return {k: 1000.0 * v / len(objs) for k, v in acc.items()}


def worker(tree: Path, cells: list[int], plain: bool, profile: bool) -> dict:
    """Time every kind x cut x cell count once in this process, importing datagen from `tree`."""
    sys.path.insert(0, str(tree))
    import datagen.geometry.fracture as F
    import datagen.geometry.labels as L
    from datagen.geometry.meshio import to_manifold
    from datagen.geometry.objects import OBJECT_KINDS, make_object

    assert Path(F.__file__).resolve().is_relative_to(tree.resolve()), F.__file__
    objs = {k: make_object(k, np.random.default_rng(OBJECT_SEED)) for k in OBJECT_KINDS}
    out: dict[str, Any] = {"times": {}, "fragments": {}, "volume_error": {}}
    for n in cells:
        for cut, amp in (("planar", 0.0), ("jagged", JAGGED)):
            for kind, obj in objs.items():
                cfg = F.FractureConfig(seed_count=(n, n), jagged_amplitude=amp)
                t = time.perf_counter()
                res = F.fracture_object(obj, cfg, np.random.default_rng(FRACTURE_SEED))
                key = f"{n}/{cut}/{kind}"
                out["times"][key] = time.perf_counter() - t
                out["fragments"][key] = _fragment_summary(res)
                if profile:
                    # Volumes before the size filter: the cells must tile the object.
                    nf = F.FractureConfig(seed_count=(n, n), jagged_amplitude=amp, min_dimension=0.0,
                                          min_thickness=0.0)
                    tiled = F.fracture_object(obj, nf, np.random.default_rng(FRACTURE_SEED))
                    out["volume_error"][key] = abs(sum(f.volume for f in tiled.fragments) / obj.mesh.volume - 1.0)
        if plain:
            for kind, obj in objs.items():
                solid = to_manifold(obj.mesh).as_original()
                rng = np.random.default_rng(FRACTURE_SEED)
                seeds = F._draw_seeds(solid, n, F.FractureConfig().seed_noise, rng)
                t = time.perf_counter()
                pieces = _plain_voronoi(solid, seeds)
                out["times"][f"{n}/plain/{kind}"] = time.perf_counter() - t
                if profile:
                    out["volume_error"][f"{n}/plain/{kind}"] = abs(sum(p.volume() for p in pieces) / solid.volume()
                                                                   - 1.0)
    if profile:
        out["profile"] = {f"{n}/{cut}": _stage_profile(F, L, objs, n, amp)
                          for n in cells for cut, amp in (("planar", 0.0), ("jagged", JAGGED))}
    return out


def _run_worker(tree: Path, cells: list[int], plain: bool, profile: bool) -> dict:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", str(tree), "--cells", *map(str, cells)]
    cmd += ["--plain"] if plain else []
    cmd += ["--profile"] if profile else []
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False, cwd=str(tree))
    if proc.returncode != 0:
        raise SystemExit(f"error: worker for {tree} failed: {proc.stderr.strip().splitlines()[-1:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _export(commit: str, dest: Path) -> None:
    """`datagen/` of `commit` into `dest` (git archive: no worktree, nothing written to .git)."""
    arch = subprocess.run(["git", "archive", "--format=tar", commit, "datagen"], cwd=ROOT, capture_output=True,
                          check=False)
    if arch.returncode != 0:
        raise SystemExit(f"error: --baseline-commit {commit}: {arch.stderr.decode().strip()}")
    subprocess.run(["tar", "-x", "-C", str(dest)], input=arch.stdout, check=True)


def _stats(values: list[float]) -> dict[str, float]:
    return {"min_ms": 1000 * float(np.min(values)), "median_ms": 1000 * float(np.median(values))}


def summarise(runs: dict[str, list[dict]], cells: list[int], kinds: list[str]) -> dict:
    """Per cell count and cut: per-kind min/median over repeats, the mean over kinds, ratios."""
    out: dict[str, Any] = {}
    for n in cells:
        for cut in ("planar", "jagged", "plain"):
            entry: dict[str, Any] = {}
            for label, reps in runs.items():
                keys = [f"{n}/{cut}/{k}" for k in kinds]
                if not reps or keys[0] not in reps[0]["times"]:
                    continue
                per_kind = {k: _stats([r["times"][f"{n}/{cut}/{k}"] for r in reps]) for k in kinds}
                entry[label] = {
                    "mean_over_kinds_min_ms": float(np.mean([v["min_ms"] for v in per_kind.values()])),
                    "mean_over_kinds_median_ms": float(np.mean([v["median_ms"] for v in per_kind.values()])),
                    "per_kind": per_kind}
            if "baseline_commit" in entry and "this_tree" in entry:
                # Same repeat, same object: the ratio of the two timings side by side.
                ratios = [runs["baseline_commit"][i]["times"][f"{n}/{cut}/{k}"] / runs["this_tree"][i]["times"][
                    f"{n}/{cut}/{k}"] for i in range(len(runs["this_tree"])) for k in kinds]
                entry["speedup_old_over_new_median"] = float(np.median(ratios))
                entry["speedup_of_mean_over_kinds_median"] = (entry["baseline_commit"]["mean_over_kinds_median_ms"]
                                                             / entry["this_tree"]["mean_over_kinds_median_ms"])
            if entry:
                out[f"{n}_cells/{cut}"] = entry
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--cells", type=int, nargs="+", default=[8, 20])
    parser.add_argument("--baseline-commit", default="4b86c1f",
                        help="commit to time side by side (default: the tree before the fracture speed-up)")
    parser.add_argument("--no-baseline-commit", action="store_true", help="time this tree and the plain split only")
    parser.add_argument("--name", default="fracture", help="results file stem")
    parser.add_argument("--worker", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--plain", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--profile", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker is not None:
        print(json.dumps(worker(args.worker, args.cells, args.plain, args.profile)))
        return
    if args.repeats < 1:
        raise SystemExit("error: --repeats must be >= 1")
    if any(n < 2 for n in args.cells):
        raise SystemExit("error: --cells must all be >= 2")
    tmp = Path(tempfile.mkdtemp(prefix="bench_fracture_"))
    try:
        trees = {"this_tree": ROOT}
        if not args.no_baseline_commit:
            _export(args.baseline_commit, tmp)
            trees = {"baseline_commit": tmp, **trees}
        runs: dict[str, list[dict]] = {label: [] for label in trees}
        for rep in range(args.repeats):
            for label, tree in trees.items():
                last = rep == args.repeats - 1
                runs[label].append(_run_worker(tree, args.cells, plain=label == "this_tree", profile=last))
                print(f"repeat {rep + 1}/{args.repeats} {label} done", file=sys.stderr, flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    from datagen.geometry.objects import OBJECT_KINDS

    kinds = list(OBJECT_KINDS)
    new = runs["this_tree"][-1]
    figures: dict[str, Any] = {
        "repeats": args.repeats, "cells": args.cells, "kinds": kinds, "jagged_amplitude": JAGGED,
        "object_seed": OBJECT_SEED, "fracture_seed": FRACTURE_SEED,
        "baseline_commit": None if args.no_baseline_commit else args.baseline_commit,
        "timing": summarise(runs, args.cells, kinds),
        "max_volume_error_rel": max(new["volume_error"].values()),
        "profile_ms_per_object": {label: reps[-1]["profile"] for label, reps in runs.items()},
    }
    if "baseline_commit" in runs:
        old = runs["baseline_commit"][-1]["fragments"]
        same = {k: _same_fragments(old[k], new["fragments"][k]) for k in old}
        rel = [abs(b / a - 1.0) for k in old if len(old[k]) == len(new["fragments"][k])
               for fa, fb in zip(old[k], new["fragments"][k], strict=True)
               for a, b in zip([fa[0], *fa[4]], [fb[0], *fb[4]], strict=True) if a != 0.0]
        figures["same_fragments_as_baseline_commit"] = {"cases": len(same), "identical": sum(same.values()),
                                                        "differing": sorted(k for k, v in same.items() if not v),
                                                        "float_rel_tol": FLOAT_REL_TOL,
                                                        "max_rel_difference": max(rel, default=0.0)}
    print(write_result(args.name, figures))


if __name__ == "__main__":
    main()
