"""Real-sensor folders for the contact U-Net: 16-bit frames keep their precision, grey-level frames are refused."""
from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from tests.tactile_unet.conftest import FRAME_HW
from training.datamodules.tactile import TactileDataset, discover_tactile, load_tactile
from training.errors import TransFragInputError


def _folder16(folder_root: Path, tmp_path: Path) -> tuple[Path, np.ndarray]:
    """The folder layout with its first frame and the background rewritten as smooth 16-bit PNGs."""
    root = tmp_path / "real16"
    shutil.copytree(folder_root, root)
    first = sorted((root / "frames").iterdir())[0]
    f8 = cv2.imread(str(first), cv2.IMREAD_COLOR).astype(np.float64)
    # A gradient finer than one 8-bit step: an 8-bit reader turns it into a staircase.
    f16 = np.clip(f8 * 257 + np.linspace(0, 200, f8.shape[1])[None, :, None], 0, 65535).astype(np.uint16)
    cv2.imwrite(str(first), f16)
    b16 = (cv2.imread(str(root / "background.png"), cv2.IMREAD_COLOR).astype(np.uint16) * 257)
    cv2.imwrite(str(root / "background.png"), b16)
    return root, f16[..., ::-1]


def test_16_bit_folder_frame_is_read_as_16_bit(folder_root: Path, tmp_path: Path) -> None:
    root, f16 = _folder16(folder_root, tmp_path)
    items = discover_tactile(root)
    rgb, bg, _m = load_tactile(items[0])
    assert rgb.dtype == np.uint16 and bg.dtype == np.uint16
    assert np.array_equal(rgb, f16)
    # The network input keeps the sub-8-bit detail: frame channels equal the 16-bit values / 65535.
    ds = TactileDataset(items[:1], FRAME_HW, True, (0.0,) * 6, (1.0,) * 6)
    x = ds[0]["image"].numpy()
    assert np.allclose(x[:3].transpose(1, 2, 0), f16 / 65535.0, atol=1e-6)


def test_grey_level_folder_frame_is_a_one_line_error(folder_root: Path, tmp_path: Path) -> None:
    root = tmp_path / "grey"
    shutil.copytree(folder_root, root)
    first = sorted((root / "frames").iterdir())[0]
    grey = cv2.imread(str(first), cv2.IMREAD_GRAYSCALE)
    for img in (grey, np.repeat(grey[..., None], 3, axis=-1)):  # one channel, and R = G = B
        cv2.imwrite(str(first), img)
        with pytest.raises(TransFragInputError, match="grey-level") as e:
            load_tactile(discover_tactile(root)[0])
        assert first.name in str(e.value) and "\n" not in str(e.value)
