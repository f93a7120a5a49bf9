"""Score-quality metrics shared by the benchmarks and the demo report (numpy only)."""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def roc_auc(pos: Sequence[float] | np.ndarray, neg: Sequence[float] | np.ndarray) -> float:
    """P(score of a random positive > a random negative), ties counted half (Mann-Whitney); nan when
    either side is empty."""
    pos, neg = np.asarray(pos, float), np.asarray(neg, float)
    if len(pos) == 0 or len(neg) == 0:
        return float("nan")
    allv = np.concatenate([pos, neg])
    order = allv.argsort(kind="mergesort")
    ranks = np.empty(len(allv))
    ranks[order] = np.arange(1, len(allv) + 1)
    for val in np.unique(allv):  # average ranks over ties
        sel = allv == val
        if sel.sum() > 1:
            ranks[sel] = ranks[sel].mean()
    return float((ranks[: len(pos)].sum() - len(pos) * (len(pos) + 1) / 2) / (len(pos) * len(neg)))
