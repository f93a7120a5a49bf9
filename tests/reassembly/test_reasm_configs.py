"""Config validation: one-line errors that name the field."""
from __future__ import annotations

import pytest

from reassembly.assembly import AssemblyConfig
from reassembly.contour import FusionConfig
from reassembly.matching import MatchConfig
from reassembly.partial import GapConfig
from reassembly.retrieval import RetrievalConfig
from reassembly.shape_align import AlignConfig


@pytest.mark.parametrize(("factory", "field"), [
    (lambda: MatchConfig(w_edge=0.5, w_grad=0.5, w_height=0.5), "w_height"),
    (lambda: MatchConfig(sigma_phi=0.0), "sigma_phi"),
    (lambda: MatchConfig(sigma_h=-1.0), "sigma_h"),
    (lambda: MatchConfig(alpha=1.5), "alpha"),
    (lambda: MatchConfig(delta=float("nan")), "delta"),
    (lambda: MatchConfig(n_bins=0), "n_bins"),
    (lambda: MatchConfig(face_turned_away_min_touched=1.5), "face_turned_away_min_touched"),
    (lambda: MatchConfig(face_touched_tol_mm=0.0), "face_touched_tol_mm"),
    (lambda: AlignConfig(w_iou=0.9, w_chamfer=0.3), "w_chamfer"),
    (lambda: RetrievalConfig(min_iou=1.2), "min_iou"),
    (lambda: RetrievalConfig(top_k=0), "top_k"),
    (lambda: FusionConfig(icp_max_dist_mm=0), "icp_max_dist_mm"),
    (lambda: GapConfig(method="sam"), "method"),
    (lambda: AssemblyConfig(min_total=-0.1), "min_total"),
])
def test_config_errors_are_one_line_and_name_the_field(factory, field: str) -> None:
    with pytest.raises(ValueError) as exc:
        factory()
    msg = str(exc.value)
    assert "\n" not in msg
    assert f".{field}:" in msg


def test_defaults_are_valid() -> None:
    cfg = MatchConfig()
    assert abs(cfg.w_edge + cfg.w_grad + cfg.w_height - 1.0) < 1e-12
    AlignConfig(), RetrievalConfig(), FusionConfig(), GapConfig(), AssemblyConfig()
