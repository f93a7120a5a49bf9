"""Frame + reference frame -> TactileProfile: contact mask, edge mask, gradient, height."""

from __future__ import annotations

import time

import cv2
import numpy as np
from scipy import ndimage

from reassembly.tactile.calibration import Calibration, default_calibration, normalised_difference
from reassembly.tactile.errors import TactileInputError
from reassembly.tactile.imageio import check_colour
from reassembly.tactile.masks import edge_mask, level_edge_mask, threshold_contact
from reassembly.tactile.poisson import poisson_dct
from reassembly.types import TactileProfile


def marker_pixels(frame: np.ndarray, background: np.ndarray, darkness: float = 0.25) -> np.ndarray:
    """Printed marker dots: pixels much darker than their neighbourhood in either frame."""
    out = np.zeros(frame.shape[:2], dtype=bool)
    for img in (frame, background):
        luma = np.asarray(img, dtype=np.float32).mean(axis=-1)
        local = cv2.GaussianBlur(luma, (0, 0), 6.0)
        out |= luma < (1.0 - darkness) * local
    return cv2.dilate(out.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)


def _fill(diff: np.ndarray, holes: np.ndarray, sigma_px: float = 3.0) -> np.ndarray:
    """Replace ``holes`` by a Gaussian-weighted average of the valid neighbours (normalised convolution)."""
    keep = (~holes).astype(np.float64)
    num = cv2.GaussianBlur(diff * keep[..., None], (0, 0), sigma_px)
    den = cv2.GaussianBlur(keep, (0, 0), sigma_px)[..., None]
    out = diff.copy()
    out[holes] = (num / np.maximum(den, 1e-6))[holes]
    return out


def _integrate(grad: np.ndarray, mask: np.ndarray, mm_per_px: float) -> np.ndarray:
    height = poisson_dct(grad[..., 0], grad[..., 1], spacing=mm_per_px)
    outside = ~mask
    if outside.any():
        height -= np.median(height[outside])
    return height


def _level_region(height: np.ndarray, mask: np.ndarray, level: float) -> np.ndarray:
    """The connected region around the deepest contact pixel indented >= ``level`` x its depth."""
    h = np.where(mask, height, -np.inf)
    peak = np.unravel_index(int(np.argmax(h)), h.shape)
    if not h[peak] > 0:
        return mask
    labels, _ = ndimage.label(h >= level * h[peak])
    return ndimage.binary_fill_holes(labels == labels[peak])


def reconstruct(
    frame_rgb: np.ndarray,
    background_rgb: np.ndarray,
    calibration: Calibration | None = None,
    contact_mask: np.ndarray | None = None,
    denoise_sigma_px: float = 0.7,
    suppress_markers: bool = False,
    threshold: float | None = None,
    edge_level: float | None = 0.5,
    contact_level: float | None = None,
) -> TactileProfile:
    """Reconstruct one GelSight frame (paper IV.B) into a TactileProfile.

    ``contact_mask`` is the learned segmentation when available; otherwise the difference image is
    thresholded.  Heights are zero on the untouched gel (the median outside the contact).
    ``edge_level`` places the edge mask on that fraction of the press depth (``level_edge_mask``:
    the top-face edge, which both sides of a break share); None keeps the contact boundary.
    ``contact_level`` (default: the calibration's) applies to a thresholded mask only: the contact is
    then the region around the deepest point indented at least that fraction of the press depth, and
    the heights are integrated again over it (a real gel's halo is not contact).
    """
    cal = calibration if calibration is not None else default_calibration()
    timings: dict[str, float] = {}
    t = time.perf_counter()
    check_colour(np.asarray(frame_rgb), "frame")
    diff = normalised_difference(frame_rgb, background_rgb)
    h, w = diff.shape[:2]
    if cal.image_size is not None and tuple(cal.image_size) != (w, h):
        raise TactileInputError(f"calibration.image_size: {tuple(cal.image_size)} != frame size {(w, h)}")
    gain = cal.gain((h, w))
    if gain is not None:
        diff = diff / np.where(np.abs(gain) > 1e-3, gain, 1e-3)
    if suppress_markers:
        diff = _fill(diff, marker_pixels(np.asarray(frame_rgb), np.asarray(background_rgb)))
    if denoise_sigma_px > 0:
        diff = cv2.GaussianBlur(diff, (0, 0), denoise_sigma_px)
    if contact_mask is None:
        mask = threshold_contact(diff, threshold)
        mask_source = "threshold"
        level = contact_level if contact_level is not None else cal.contact_level
    else:
        mask = np.asarray(contact_mask).astype(bool)
        mask_source = "given"
        level = None
        if mask.shape != (h, w):
            raise TactileInputError(f"contact_mask: shape {mask.shape} != frame {(h, w)}")
    if not mask.any():
        raise TactileInputError(f"contact_mask: empty (no contact found, mask source: {mask_source})")
    timings["normalise_ms"] = (time.perf_counter() - t) * 1e3
    t = time.perf_counter()
    grad = cal.gradient(diff, mask)
    timings["photometric_ms"] = (time.perf_counter() - t) * 1e3
    t = time.perf_counter()
    height = _integrate(grad, mask, cal.mm_per_px)
    if level is not None:
        mask = _level_region(height, mask, level)
        grad[~mask] = 0.0
        height = _integrate(grad, mask, cal.mm_per_px)
        mask_source = f"threshold+level {level:g}"
    timings["poisson_ms"] = (time.perf_counter() - t) * 1e3
    return TactileProfile(
        contact_mask=mask,
        edge_mask=edge_mask(mask) if edge_level is None else level_edge_mask(height, mask, edge_level),
        gradient=grad,
        height_mm=height,
        mm_per_px=cal.mm_per_px,
        rgb=np.asarray(frame_rgb),
        meta={"mask_source": mask_source, "timings": timings, "calibration": cal.meta.get("source", ""),
              "calibration_model": cal.model},
    )
