"""Screen matcher settings on exp5 objects at the matching step's cost.

Building an exp5 object (its break, presses and side presses: the GelSight simulator) costs most of a
``bench_exp5_complete.py`` run, and it does not depend on the matcher. This script builds each object once
from its own streams (``bench_exp5_complete.build_object``), keeps it in ``--cache`` (pickled, written
atomically), and then matches and assembles it under each variant, clean and with the benchmark's 0.75 mm
mask noise: the visual-tactile run with faces, as the benchmark scores it (``evaluate_object``,
``degraded_pass``, the same summaries).

    python benchmarks/screen_exp5_match.py --seed 5 --objects 15 --variant no_refine:face_refine=false \\
        [--variant NAME:FIELD=VALUE,FIELD=VALUE ...] [--name screen_exp5_seed5]

The library's MatchConfig is always run as ``base``. Use tuning seeds (5): the report seed set (2028) is for
the decision's confirmation, not for the choice.
"""
from __future__ import annotations

import argparse
import hashlib
import inspect
import os
import pickle
import sys
import tempfile
from pathlib import Path

import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_exp5_complete import (  # noqa: E402
    BuiltObject,
    _auc_summary,
    _run_summary,
    build_object,
    degraded_pass,
    evaluate_object,
    object_name,
)
from common import source_fingerprint, write_result  # noqa: E402

from reassembly.matching.config import MatchConfig, with_overrides  # noqa: E402
from simworld.face_presses import FacePressConfig  # noqa: E402
from simworld.scenes import TactileSampling  # noqa: E402

RUN = "visual_tactile_faces"
ROOT = Path(__file__).resolve().parents[1]


def parse_variant(text: str) -> tuple[str, list[str], MatchConfig]:
    """``NAME:FIELD=VALUE,FIELD=VALUE`` -> (name, the FIELD=VALUE items, the library MatchConfig with them)."""
    name, sep, body = text.partition(":")
    if not sep or not name:
        raise SystemExit(f"error: --variant: expected NAME:FIELD=VALUE[,FIELD=VALUE], got {text!r}")
    items = [x for x in body.split(",") if x]
    try:
        return name, items, with_overrides(MatchConfig(), items)
    except ValueError as e:
        raise SystemExit(f"error: --variant {name}: {e}") from None


# What building an object runs: the simulator, the tactile reconstruction, the fusion and the face
# patches; not the matcher or the planner, so that screening a matcher edit reuses the built objects.
# tests/reassembly_bench/test_rbench_screen_cache.py checks that building loads no other project module.
BUILD_SOURCES = ("core", "datagen/__init__.py", "datagen/geometry", "datagen/placement.py", "datagen/tactile_sim",
                 "simworld", "reassembly/tactile", "reassembly/__init__.py",
                 "reassembly/_validate.py", "reassembly/contour.py", "reassembly/edge_sampling.py",
                 "reassembly/face_match.py", "reassembly/geometry.py", "reassembly/icp.py", "reassembly/types.py")


def build_fingerprint() -> str:
    """sha256 of the sources building an object runs, and of the benchmark's own builder functions."""
    h = hashlib.sha256(source_fingerprint(*BUILD_SOURCES).encode())
    for fn in (build_object, object_name):
        h.update(inspect.getsource(fn).encode())
    return h.hexdigest()


def parse_shard(text: str) -> tuple[int, int]:
    """``I/N`` -> (I, N), with 0 <= I < N."""
    i, sep, n = text.partition("/")
    try:
        shard, count = int(i), int(n)
    except ValueError:
        shard, count = -1, 0
    if not sep or count < 1 or not 0 <= shard < count:
        raise SystemExit(f"error: --shard: expected I/N with 0 <= I < N, got {text!r}")
    return shard, count


def load_or_build(cache: Path, seed: int, k: int, kinds: list[str], mm_per_px: float,
                  code: str) -> tuple[str, BuiltObject]:
    """Object ``k``, from the cache when this code built it there: the file name carries ``code``, the build
    sources' fingerprint (``build_fingerprint``), as the benchmark's checkpoints do, so an edit to the simulator
    or the fusion rebuilds it. Taken once per run, so that a source edited mid-run does not split one run's
    objects between two keys."""
    name, material, kind = object_name(k, kinds)
    path = cache / f"seed{seed}_k{k}_{name}_mm{mm_per_px:g}_{code}.pkl"
    if path.is_file():
        try:
            with path.open("rb") as f:
                return name, pickle.load(f)
        except Exception as e:  # unpickling a damaged file can raise nearly anything
            raise SystemExit(f"error: {path}: not a readable cached object ({e}); delete it to rebuild") from None
    built = build_object(name, kind, material, seed, k, mm_per_px, (5, 5), TactileSampling(), FacePressConfig())
    cache.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=cache, suffix=".part")
    with os.fdopen(fd, "wb") as f:
        pickle.dump(built, f)
    os.replace(tmp, path)
    return name, built


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--objects", type=int, default=15)
    ap.add_argument("--kinds", default="dish,pane,lid")
    ap.add_argument("--mm-per-px", type=float, default=0.25)
    ap.add_argument("--mask-noise-mm", type=float, default=0.75)
    ap.add_argument("--variant", action="append", default=[], help="NAME:FIELD=VALUE[,FIELD=VALUE] (MatchConfig)")
    ap.add_argument("--cache", type=Path, default=None, help="built objects (default outputs/exp5_objects)")
    ap.add_argument("--name", default=None, help="result name (default screen_exp5_seed<S>)")
    ap.add_argument("--shard", default="0/1", help="I/N: only objects k with k %% N == I (run N processes)")
    ap.add_argument("--rows", action="store_true", help="also write every object's pair rows (for re-scoring)")
    a = ap.parse_args(argv)
    shard, n_shards = parse_shard(a.shard)
    kinds = [k.strip() for k in a.kinds.split(",") if k.strip()]
    variants = [("base", [], MatchConfig())] + [parse_variant(v) for v in a.variant]
    cache = a.cache or ROOT / "outputs" / "exp5_objects"
    rows: dict[str, dict[str, list[dict]]] = {n: {"clean": [], "noisy": []} for n, _, _ in variants}
    names: list[str] = []
    code = build_fingerprint()[:12]
    for k in tqdm([k for k in range(a.objects) if k % n_shards == shard], desc="objects", unit="obj"):
        name, b = load_or_build(cache, a.seed, k, kinds, a.mm_per_px, code)
        names.append(name)
        for vname, _, cfg in variants:
            res, _, _ = evaluate_object(b.obj, b.fused, b.fused_use, b.faces, cfg)
            rows[vname]["clean"].append(res)
            if a.mask_noise_mm > 0:
                noisy = degraded_pass(b.obj, b.profiles, a.mask_noise_mm / a.mm_per_px,
                                      np.random.default_rng([a.seed, k, 99]), b.faces, (RUN,), cfg)
                rows[vname]["noisy"].append(noisy[RUN])
    figures: dict = {"seed": a.seed, "objects": a.objects, "shard": a.shard, "kinds": kinds,
                     "mask_noise_mm": a.mask_noise_mm, "run": RUN, "variants": {}}
    for vname, over, _ in variants:
        figures["variants"][vname] = {"overrides": over}
        for mode, rs in rows[vname].items():
            if not rs:
                continue
            s = {**_run_summary(rs), **_auc_summary(rs)}
            figures["variants"][vname][mode] = s
            if a.rows:
                s["rows"] = {n: {"pairs": r["pairs"], "false_pair_terms": r["false_pair_terms"],
                                 "n_fragments": r["n_fragments"], "placed": r["placed_within_1mm_2deg"]}
                             for n, r in zip(names, rs, strict=True)}
            auc = s["auc_mates_vs_strangers"].get("total", {}).get("auc")
            auc_all = s["auc_true_vs_false_pairs"].get("total", {}).get("auc")
            print(f"{vname:>14} {mode}: placed {s['placed_pieces']}, "
                  f"pairs right {s['true_pairs_correct_transform']:.3f}, "
                  f"AUC mates/strangers {auc:.3f}, true/false {auc_all:.3f}, {s['seconds_per_pair']:.2f} s/pair")
    out = write_result(a.name or f"screen_exp5_seed{a.seed}", figures)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
