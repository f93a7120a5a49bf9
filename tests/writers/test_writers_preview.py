from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from datagen.writers.preview import preview_size, write_preview
from datagen.writers.readers import read_png


def test_preview_size_and_content(tmp_path: Path, make_dataset) -> None:
    root = make_dataset(tmp_path, [0, 1, 2, 3, 4, 5, 6], finalize=False)
    out = write_preview(root, cols=3, tile=(64, 48))
    assert out == root / "preview.png"
    sheet = read_png(out, color=True)
    w, h = preview_size(7, cols=3, tile=(64, 48))
    assert sheet.shape == (h, w, 3)
    assert (w, h) == (3 * 128 + 4 * 4, 3 * (48 + 18) + 4 * 4)
    # the mask half of the first cell holds coloured instances, not just background
    mask_half = sheet[4:52, 4 + 64:4 + 128]
    assert len(np.unique(mask_half.reshape(-1, 3), axis=0)) >= 3


def test_preview_caps_images_and_custom_path(tmp_path: Path, make_dataset) -> None:
    root = make_dataset(tmp_path / "ds", list(range(10)), finalize=False)
    out = write_preview(root, tmp_path / "sheet.png", max_images=4, cols=6)
    assert read_png(out, color=True).shape[1::-1] == preview_size(4, cols=6)


def test_preview_empty(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no complete samples"):
        write_preview(tmp_path)
