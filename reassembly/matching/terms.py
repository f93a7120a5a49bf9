"""The terms of the pair score S(T), as a registry of scorers over one contact.

S(T) is a weighted mean of terms, each computed on the same contact: edge B moved by T onto edge A and
the points of A that touch it. The paper's three terms (edge, gradient, height) are registered here; a new
term is one function registered by name plus its weight in ``MatchConfig.extra_terms``, and nothing else
in the matcher changes. A term returns ``None`` where its data is missing on the contact (no tactile
gradients, say); the weights of the terms present are then renormalised.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from reassembly.matching.edge import edge_score_from_distances
from reassembly.matching.gradient import gradient_score
from reassembly.matching.height import complementary_distance, height_range_ratio, height_score, profile_extrema

if TYPE_CHECKING:
    from reassembly.matching.config import MatchConfig
    from reassembly.matching.edgeset import EdgeSet


@dataclass(frozen=True)
class Contact:
    """Edge set B moved by T onto edge set A, and which points of A touch it."""

    A: EdgeSet
    B: EdgeSet
    T: np.ndarray  # 3x3, B frame -> A frame
    B_points: np.ndarray  # B's points moved by T
    B_gradient: np.ndarray  # B's gradients rotated by T
    distance: np.ndarray  # per point of A: distance to the nearest moved point of B
    nearest: np.ndarray  # per point of A: index of that point in B
    touching: np.ndarray  # per point of A: distance < contact tolerance
    cfg: MatchConfig

    @cached_property
    def pairs(self) -> np.ndarray:
        """(index in A, index in B) of the touching points."""
        return np.column_stack([np.nonzero(self.touching)[0], self.nearest[self.touching]])

    @cached_property
    def b_touching(self) -> np.ndarray:
        """Per point of B: matched by some touching point of A."""
        sel = np.zeros(len(self.B.points), dtype=bool)
        sel[self.nearest[self.touching]] = True
        return sel


ContactTerm = Callable[[Contact], "float | None"]
_TERMS: dict[str, ContactTerm] = {}
BUILTIN_TERMS = ("edge", "grad", "height")  # weighted by MatchConfig.w_edge, w_grad, w_height


def register_term(name: str) -> Callable[[ContactTerm], ContactTerm]:
    """Decorator: register ``fn(contact) -> float in [0, 1] | None`` as the score term ``name``."""
    if not isinstance(name, str) or not name.isidentifier():
        raise ValueError(f"register_term: name must be an identifier, got {name!r}")

    def deco(fn: ContactTerm) -> ContactTerm:
        if name in _TERMS and _TERMS[name] is not fn:
            raise ValueError(f"register_term: a term named {name!r} is already registered")
        _TERMS[name] = fn
        return fn

    return deco


def unregister_term(name: str) -> None:
    """Remove a registered term (tests and plug-ins that register temporary terms); built-ins stay."""
    if name in BUILTIN_TERMS:
        raise ValueError(f"unregister_term: {name!r} is one of the paper's terms")
    _TERMS.pop(name, None)


def registered_terms() -> tuple[str, ...]:
    return tuple(_TERMS)


def get_term(name: str) -> ContactTerm:
    try:
        return _TERMS[name]
    except KeyError:
        raise ValueError(f"MatchConfig.extra_terms: unknown score term {name!r} "
                         f"(registered: {', '.join(_TERMS)})") from None


@register_term("edge")
def edge_term(c: Contact) -> float:
    """s_edge: how closely B's points lie on A's over the contact."""
    return edge_score_from_distances(c.distance[c.touching], c.cfg.edge_scale_mm)


@register_term("grad")
def gradient_term(c: Contact) -> float | None:
    """S_grad: orientation histograms of the tactile gradients in windows around matched points."""
    cfg = c.cfg
    return gradient_score(c.A.points, c.A.gradient, c.B_points, c.B_gradient, c.pairs, cfg.window_mm,
                          cfg.sigma_phi, cfg.sigma_h, cfg.n_bins, cfg.gradient_one_sided_as_mismatch)


def _run_extrema(es: EdgeSet, sel: np.ndarray, cfg: MatchConfig) -> tuple[np.ndarray, np.ndarray]:
    """Extrema of the height profile along each run, restricted to the selected (contact) points."""
    mx, mn = [], []
    for run in es.runs:
        r = run[sel[run]]
        if len(r) < 3:
            continue
        imax, imin = profile_extrema(es.height[r], cfg.extrema_k, cfg.extrema_prominence)
        mx.append(r[imax])
        mn.append(r[imin])
    empty = np.zeros(0, int)
    return (np.concatenate(mx) if mx else empty), (np.concatenate(mn) if mn else empty)


@register_term("height")
def height_term(c: Contact) -> float | None:
    """S_height: extrema of the height profile along A's contact part against B's matched part."""
    cfg, A, B = c.cfg, c.A, c.B
    hA, hB = A.height[c.touching], B.height[c.b_touching]
    if np.isfinite(hA).sum() < 3 or np.isfinite(hB).sum() < 3:
        return None
    amax, amin = _run_extrema(A, c.touching, cfg)
    bmax, bmin = _run_extrema(B, c.b_touching, cfg)
    if cfg.complementary:
        dist = complementary_distance(A.points[amax], A.points[amin], c.B_points[bmax], c.B_points[bmin])
    else:  # like-for-like surfaces: peaks meet peaks
        dist = complementary_distance(A.points[amax], A.points[amin], c.B_points[bmin], c.B_points[bmax])
    return height_score(dist, height_range_ratio(hA, hB), cfg.alpha, cfg.delta)


def evaluate_terms(c: Contact) -> dict[str, float | None]:
    """Every weighted term of ``c.cfg`` on the contact, built-ins first, then the extra terms in order."""
    return {name: get_term(name)(c) for name, _ in c.cfg.term_weights()}


def weighted_total(values: dict[str, float | None], weights: tuple[tuple[str, float], ...]) -> float:
    """Mean of the present terms under their weights, renormalised; the edge term alone if none has weight."""
    present = [(w, values[n]) for n, w in weights if values[n] is not None]
    wsum = sum(w for w, _ in present)
    return sum(w * s for w, s in present) / wsum if wsum > 0 else float(values["edge"])


__all__ = ["BUILTIN_TERMS", "Contact", "ContactTerm", "edge_term", "evaluate_terms", "get_term", "gradient_term",
           "height_term", "register_term", "registered_terms", "unregister_term", "weighted_total"]
