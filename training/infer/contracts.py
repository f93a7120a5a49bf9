"""A checkpoint's I/O contract, built from what training stored in it (``hyper_parameters``): the one
object that training's evaluation uses and that the exporters write into the ONNX metadata.

No torch import here: the hyper-parameters are plain dicts.
"""
from __future__ import annotations

from typing import Any

from core.contracts import ContactContract, ContractError, MaterialContract, SegmenterContract
from core.contracts.contact import default_mean_std
from core.contracts.material import IMAGENET_MEAN, IMAGENET_STD, TACTILE_MEAN, TACTILE_STD
from core.postprocess import PostprocessParams
from training.errors import TransFragInputError

CONTACT_FORMAT = "transfrag-tactile-contact/1"
# train_material.py records crop_margin in every checkpoint; one built without it (tests, older code) was
# cropped by MaterialPairsDataModule at its default, which this equals (a test keeps the two equal).
DEFAULT_CROP_MARGIN = 0.1


def is_contact(hp: dict[str, Any]) -> bool:
    return (hp.get("data_meta") or {}).get("format") == CONTACT_FORMAT


def segmenter_contract(hp: dict[str, Any], params: PostprocessParams, where: str) -> SegmenterContract:
    """The segmenter's contract from ``data_meta`` (input size, mean/std) and the post-processing."""
    dm = hp.get("data_meta") or {}
    size = int(dm.get("img_size", hp["model"].get("img_size", 224)))
    hw = tuple(int(v) for v in dm.get("input_size_hw") or (size, size))
    try:
        return SegmenterContract(hw, tuple(dm.get("mean", IMAGENET_MEAN)), tuple(dm.get("std", IMAGENET_STD)),
                                 params, channel_order=str(dm.get("channel_order", "RGB")))
    except ContractError as e:
        raise TransFragInputError(f"{where}: {e}") from None


def contact_contract(hp: dict[str, Any], threshold: float, where: str) -> ContactContract:
    """The contact U-Net's contract from the tactile data module's ``data_meta``."""
    dm = hp.get("data_meta") or {}
    use_diff = bool(dm.get("use_difference", True))
    m, s = default_mean_std(use_diff)
    frame = dm.get("frame_size_hw")
    try:
        return ContactContract(tuple(int(v) for v in dm["input_size_hw"]), use_diff, tuple(dm.get("mean", m)),
                               tuple(dm.get("std", s)), float(threshold),
                               tuple(int(v) for v in frame) if frame else None)
    except KeyError:
        raise TransFragInputError(f"{where}: data_meta has no input_size_hw (not a tactile U-Net checkpoint)") from None
    except ContractError as e:
        raise TransFragInputError(f"{where}: {e}") from None


def material_contract(hp: dict[str, Any], where: str) -> MaterialContract:
    """The material classifier's contract, including the crop margin training cropped with."""
    dm = hp.get("data_meta") or {}
    try:
        return MaterialContract(
            str(hp["model"].get("variant", "")), tuple(hp.get("class_names") or ()),
            float(dm.get("crop_margin", DEFAULT_CROP_MARGIN)),
            int(dm.get("visual_size", 224)), int(dm.get("tactile_size", 128)),
            tuple(dm.get("visual_mean", IMAGENET_MEAN)), tuple(dm.get("visual_std", IMAGENET_STD)),
            tuple(dm.get("tactile_mean", TACTILE_MEAN)), tuple(dm.get("tactile_std", TACTILE_STD)),
            bool(dm.get("mask_background", False)))
    except ContractError as e:
        raise TransFragInputError(f"{where}: {e}") from None
