from __future__ import annotations

import pytest
import torch

from training.losses import BCEDiceLoss, TverskyLoss, build_loss, tversky_from_probs


def _t(v: list[float]) -> torch.Tensor:
    return torch.tensor(v, dtype=torch.float32).view(1, 1, 1, -1)


@pytest.mark.parametrize(
    ("pred", "target", "expected"),
    [
        # TP=1, FN=1, FP=1: 1 - 1/(1 + 0.7 + 0.3)
        ([1, 0, 1, 0], [1, 1, 0, 0], 0.5),
        # TP=2, FN=2, FP=0: 1 - 2/(2 + 0.7*2)
        ([1, 1, 0, 0, 0, 0, 0, 0], [1, 1, 1, 1, 0, 0, 0, 0], 1 - 2 / 3.4),
        # TP=4, FN=0, FP=2: 1 - 4/(4 + 0.3*2)
        ([1, 1, 1, 1, 1, 1, 0, 0], [1, 1, 1, 1, 0, 0, 0, 0], 1 - 4 / 4.6),
        # soft: p=0.5 everywhere, TP=FN=FP=0.5: 1 - 0.5/(0.5 + 0.35 + 0.15)
        ([0.5, 0.5], [1, 0], 0.5),
        ([1, 1, 0], [1, 1, 0], 0.0),
        ([0, 0, 0], [1, 1, 0], 1.0),
    ],
)
def test_tversky_hand_cases(pred: list[float], target: list[float], expected: float) -> None:
    got = tversky_from_probs(_t(pred), _t(target), alpha=0.7, beta=0.3, smooth=0.0)
    assert got.item() == pytest.approx(expected, abs=1e-6)


def test_tversky_penalises_misses_more_than_false_alarms() -> None:
    target = _t([1, 1, 1, 1, 0, 0, 0, 0])
    miss_two = tversky_from_probs(_t([1, 1, 0, 0, 0, 0, 0, 0]), target, smooth=0.0)
    two_extra = tversky_from_probs(_t([1, 1, 1, 1, 1, 1, 0, 0]), target, smooth=0.0)
    assert miss_two > two_extra


def test_tversky_on_logits_and_empty_masks() -> None:
    loss = TverskyLoss(0.7, 0.3, smooth=1.0)
    big = 30.0
    assert loss(_t([big, big, -big]), _t([1, 1, 0])).item() == pytest.approx(0.0, abs=1e-6)
    assert loss(_t([-big, -big]), _t([0, 0])).item() == pytest.approx(0.0, abs=1e-6)  # no 0/0


def test_bce_dice_and_builder() -> None:
    logits, target = _t([0.0, 0.0]), _t([1, 0])
    bd = BCEDiceLoss()(logits, target).item()
    # BCE of p=0.5 is ln 2; soft Dice with TP=FN=FP=0.5, smooth 1: 1 - 1.5/(0.5+0.25+0.25+1)
    assert bd == pytest.approx(torch.log(torch.tensor(2.0)).item() + (1 - 1.5 / 2.0), abs=1e-6)
    cfg = {"name": "tversky", "tversky": {"alpha": 0.6, "beta": 0.4}, "bce": {"pos_weight": None}}
    built = build_loss(cfg)
    assert isinstance(built, TverskyLoss) and built.alpha == 0.6
    assert type(build_loss({"name": "bce", "tversky": {"alpha": 0.7}, "bce": {}})).__name__ == "BCELoss"
    with pytest.raises(ValueError, match="loss.name"):
        build_loss({"name": "focal"})
