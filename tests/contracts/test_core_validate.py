"""core.validate: one line naming the field, the caller's exception class, normalised return values."""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest

from core import validate as v


class MyError(ValueError):
    pass


def _raises(fn, *needles: str, error: type[ValueError] = v.ValidationError) -> str:
    with pytest.raises(error) as ei:
        fn()
    text = str(ei.value)
    assert "\n" not in text
    for needle in needles:
        assert needle in text, (needle, text)
    return text


@pytest.mark.parametrize("value", [True, "1", None, math.nan, math.inf, 0.5, -1])
def test_number_integer_refuses_non_integers(value) -> None:
    text = _raises(lambda: v.number("workers", value, low=1, integer=True), "workers: expected an integer >= 1")
    assert text.endswith(f"got {value!r}")


def test_number_bounds_and_wording() -> None:
    assert v.number("x", 3, low=0) == 3.0 and isinstance(v.number("x", 3, low=0), float)
    assert v.number("n", np.int64(4), low=1, integer=True) == 4
    assert v.number("n", None, low=1, integer=True, optional=True) is None
    _raises(lambda: v.number("n", 0, low=1, integer=True, optional=True), "n: expected an integer >= 1 or null")
    _raises(lambda: v.number("s", 0, low=0, low_open=True), "s: expected a number > 0, got 0")
    _raises(lambda: v.number("s", 2.5, low=0, high=2), "s: expected a number in [0, 2], got 2.5")
    _raises(lambda: v.number("s", math.nan), "s: expected a finite number, got nan")
    _raises(lambda: v.number("s", -1, low=0, reason="must be >= 0"), "s: must be >= 0, got -1")


def test_callers_exception_class_is_raised() -> None:
    for fn in (lambda e: v.number("a", "x", error=e), lambda e: v.boolean("b", 1, error=e),
               lambda e: v.one_of("c", "z", ("x", "y"), error=e), lambda e: v.min_max("d", [2, 1], error=e),
               lambda e: v.weights("w", {}, error=e), lambda e: v.writable_dir("o", "", error=e),
               lambda e: v.unit_interval("p", 2, error=e), lambda e: v.finite_positive("f", 0, error=e),
               lambda e: v.vector("v", [1, 2], 3, error=e), lambda e: v.of_type("t", 1, str, error=e)):
        with pytest.raises(MyError):
            fn(MyError)


def test_choice_boolean_probability_type() -> None:
    assert v.one_of("optics", "taxim", ("lambertian", "taxim")) == "taxim"
    _raises(lambda: v.one_of("optics", "toy", ("lambertian", "taxim")),
            "optics: expected one of lambertian, taxim, got 'toy'")
    _raises(lambda: v.one_of("k", [1], {"a"}), "k: expected one of a")  # unhashable: refused, not a TypeError
    _raises(lambda: v.one_of("k", "x", ("a",), reason="must be one of ('a',)"), "k: must be one of ('a',), got 'x'")
    assert v.boolean("b", False) is False
    _raises(lambda: v.boolean("markers.enabled", "yes"), "markers.enabled: expected true or false, got 'yes'")
    assert v.unit_interval("p", 1) == 1.0
    for bad in (-0.1, 1.5, math.nan, True):
        _raises(lambda bad=bad: v.unit_interval("p", bad), "p: expected a probability in [0, 1]")
    assert v.of_type("port", "COM1", str) == "COM1" and v.of_type("f", 2, float) == 2.0
    _raises(lambda: v.of_type("unit", True, int), "unit: expected int, got True")
    _raises(lambda: v.of_type("s", 1.5, (str, int)), "s: expected str/int, got 1.5")


def test_min_max_pairs() -> None:
    assert v.min_max("r", [1, 2]) == (1.0, 2.0) and v.min_max("r", 3, integer=True) == (3, 3)
    _raises(lambda: v.min_max("r", [2, 1]), "r: min 2 > max 1")
    _raises(lambda: v.min_max("r", [0, 1], low=0.5), "r: min 0 is below the allowed 0.5")
    _raises(lambda: v.min_max("r", [0, 9], high=5), "r: max 9 is above the allowed 5")
    _raises(lambda: v.min_max("r", [math.nan, 1]), "r: range bounds must be finite numbers, got [nan, 1]")
    _raises(lambda: v.min_max("r", [1.5, 3], integer=True), "r: range bounds must be integers")
    _raises(lambda: v.min_max("r", [True, 3]), "r: range bounds must be numbers")
    _raises(lambda: v.min_max("r", "1,2"), "r: expected [min, max], got '1,2'")


def test_weights_vector_positive() -> None:
    assert v.weights("m", {"glass": 1, "acrylic": 0}, ("glass", "acrylic")) == {"glass": 1.0, "acrylic": 0.0}
    _raises(lambda: v.weights("m", {"wood": 1}, ("glass",)), "m: unknown name 'wood' (known: glass)")
    _raises(lambda: v.weights("m", {"glass": -1}), "m.glass: weight must be a number >= 0, got -1")
    _raises(lambda: v.weights("m", {"glass": 0}), "m: at least one weight must be > 0")
    assert v.vector("tcp", [[1, 2], [3, 4]], 4) == (1.0, 2.0, 3.0, 4.0)
    _raises(lambda: v.vector("tcp", [1, math.inf, 2], 3), "tcp: expected 3 finite numbers")
    _raises(lambda: v.vector("tcp", ["a"], 1), "tcp: expected 1 numbers")
    assert v.finite_positive("scale", np.float32(0.5)) == 0.5
    _raises(lambda: v.finite_positive("scale", True), "scale: must be a finite number > 0, got True")


def test_writable_dir(tmp_path: Path) -> None:
    assert v.writable_dir("out", tmp_path / "a" / "b") == (tmp_path / "a" / "b").absolute()
    (tmp_path / "file").write_text("x")
    _raises(lambda: v.writable_dir("out", tmp_path / "file" / "sub"), "out:", "is not a directory", "(in ")
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    _raises(lambda: v.writable_dir("out", tmp_path / "dangling" / "x"), "is a dangling symbolic link")
    if os.geteuid() != 0:  # root writes anywhere
        ro = tmp_path / "ro"
        ro.mkdir(mode=0o500)
        _raises(lambda: v.writable_dir("out", ro / "x"), f"out: directory {ro} is not writable")


def test_arrays() -> None:
    m = np.zeros((4, 5), bool)
    _raises(lambda: v.mask_2d("mask", m), "mask: is empty")
    m[1, 1] = True
    assert v.mask_2d("mask", m) is m
    _raises(lambda: v.mask_2d("mask", np.ones((2, 2, 2))), "mask: expected (H, W), got shape (2, 2, 2)")
    _raises(lambda: v.mask_2d("mask", [[1]]), "mask: expected a numpy (H, W) array, got list")
    assert v.points_2d("pts", [[0, 0], [1, 0], [0, 1]]).shape == (3, 2)
    _raises(lambda: v.points_2d("pts", [[0, 0]]), "pts: needs at least 3 points, got 1")
    _raises(lambda: v.points_2d("pts", [[0, 0], [1, np.nan], [0, 1]]), "pts: holds NaN")
