"""Which features of a returned pair match tell a mate from a false pair? (exp5, from screen rows)

Reads the pair rows that ``screen_exp5_match.py --rows`` writes (one file per shard), and reports, for the
matches as the matcher returned them, each feature's ROC AUC of mates against every other pair and against
strangers: the score terms, the coverage, the contact length, and the score scaled by the contact length
(a candidate pair score: strangers should not touch over a long stretch). It also fits a logistic model on
all of them *in sample*: an optimistic ceiling for any re-scoring of the returned matches, since what it
cannot separate only a better search (the pose) can.

    python benchmarks/diag_exp5_pair_features.py benchmarks/results/screen_exp5_seed5_base_s17.json \\
        [more shard files] [--variant base] [--name diag_exp5_pair_features_seed5]
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import write_result  # noqa: E402

from reassembly.metrics import roc_auc  # noqa: E402

STRANGER_MM = 1.0  # as bench_exp5_complete: pairs sharing less than this are strangers
FEATURES = ("total", "edge", "gradient", "height", "face", "face_present", "coverage", "contact_mm", "accepted")


def pair_features(row: dict) -> list[float]:
    """A pair row's features; a rejected match has 0 for its terms (as the benchmark scores it)."""
    terms = row.get("terms", row)  # mates keep their terms apart, false pairs inline
    accepted = terms["total"] > 0
    face = terms["face"]
    return [terms["total"], terms["edge"] or 0.0, terms["gradient"] or 0.0, terms["height"] or 0.0,
            0.0 if face is None else face, float(face is not None),
            float(row["coverage"]) if accepted else 0.0, float(row["contact_mm"]) if accepted else 0.0,
            float(accepted)]


def load_rows(paths: list[Path], variant: str, mode: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(features, label 1 = mate, shared outline mm) of every pair in the files' rows."""
    X, y, shared = [], [], []
    for path in paths:
        try:
            figures = json.loads(path.read_text())["figures"]
            rows = figures["variants"][variant][mode]["rows"]
        except (OSError, ValueError, KeyError) as e:
            raise SystemExit(f"error: {path}: no {variant}/{mode} rows ({e}); "
                             "run screen_exp5_match.py --rows") from None
        for obj in rows.values():
            for row, label in [(r, 1) for r in obj["pairs"]] + [(r, 0) for r in obj["false_pair_terms"]]:
                if "contact_mm" not in row:
                    raise SystemExit(f"error: {path}: pair rows without contact_mm (written by older code)")
                X.append(pair_features(row))
                y.append(label)
                shared.append(row["shared_mm"])
    return np.asarray(X, float), np.asarray(y, int), np.asarray(shared, float)


def in_sample_logistic(X: np.ndarray, y: np.ndarray, ridge: float = 0.01) -> np.ndarray:
    """Scores of a ridge-regularised logistic fit of y on X (standardised), evaluated on the same rows."""
    mu, sd = X.mean(axis=0), X.std(axis=0)
    Z = np.column_stack([np.ones(len(X)), (X - mu) / np.where(sd > 0, sd, 1.0)])

    def nll(w: np.ndarray) -> float:
        z = Z @ w
        return float(np.sum(np.logaddexp(0.0, z) - y * z) + ridge * np.sum(w[1:] ** 2))

    w = minimize(nll, np.zeros(Z.shape[1]), method="BFGS").x
    return Z @ w


def summarise(X: np.ndarray, y: np.ndarray, shared: np.ndarray, contact_refs_mm: tuple[float, ...]) -> dict:
    pos, neg = y == 1, y == 0
    strangers = neg & (shared < STRANGER_MM)

    def aucs(score: np.ndarray) -> dict:
        return {"vs_every_other_pair": round(roc_auc(score[pos], score[neg]), 4),
                "vs_strangers": round(roc_auc(score[pos], score[strangers]), 4)}

    out: dict = {"n_mates": int(pos.sum()), "n_false": int(neg.sum()), "n_strangers": int(strangers.sum()),
                 "features": {n: aucs(X[:, i]) for i, n in enumerate(FEATURES)}}
    total, contact = X[:, FEATURES.index("total")], X[:, FEATURES.index("contact_mm")]
    out["total_times_contact_share"] = {f"{ref:g}_mm": aucs(total * np.minimum(1.0, contact / ref))
                                        for ref in contact_refs_mm}
    out["contact_mm_quantiles"] = {
        name: [round(float(q), 1) for q in np.quantile(contact[m], [0.1, 0.25, 0.5, 0.75, 0.9])]
        for name, m in (("mates", pos), ("strangers", strangers), ("near_mates", neg & ~strangers)) if m.any()}
    out["logistic_in_sample_ceiling"] = aucs(in_sample_logistic(X, y))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("rows", nargs="+", type=Path, help="screen_exp5_match.py --rows result files (shards)")
    ap.add_argument("--variant", default="base")
    ap.add_argument("--name", default=None, help="result name (default diag_exp5_pair_features)")
    a = ap.parse_args(argv)
    figures: dict = {"sources": [str(p) for p in a.rows], "variant": a.variant}
    for mode in ("clean", "noisy"):
        X, y, shared = load_rows(a.rows, a.variant, mode)
        figures[mode] = s = summarise(X, y, shared, (5.0, 10.0, 20.0, 40.0))
        print(f"{mode}: {s['n_mates']} mates, {s['n_false']} false pairs ({s['n_strangers']} strangers)")
        for name, v in s["features"].items():
            print(f"  {name:>13}: AUC {v['vs_every_other_pair']:.3f} (strangers {v['vs_strangers']:.3f})")
        c = s["logistic_in_sample_ceiling"]
        print(f"  logistic on all, in sample: {c['vs_every_other_pair']:.3f} (strangers {c['vs_strangers']:.3f})")
        print(f"  contact mm (10/25/50/75/90 %): {s['contact_mm_quantiles']}")
    out = write_result(a.name or "diag_exp5_pair_features", figures)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
