"""Orientation correspondence before matching (paper: flip the first tactile image along its midline).

The two GelSight sensors face each other across the gripper, so one sees the fracture mirrored;
flipping one image undoes that. ``flip_profile`` does it in sensor space and keeps the pose
consistent (every pixel still maps to the same fragment point). In the fragment frame the same
step is ``complement_gradients``: for mating surfaces the height relief of one side is the
negative of the other's, so its gradient field is negated.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from reassembly.contour import FusedContour
from reassembly.types import TactileProfile


def flip_profile(profile: TactileProfile, axis: str = "vertical") -> TactileProfile:
    """Mirror a tactile frame about its vertical (x -> W-1-x) or horizontal (y -> H-1-y) midline."""
    H, W = profile.contact_mask.shape
    if axis == "vertical":
        col, comp, F = 1, 0, np.array([[-1.0, 0.0, W - 1.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    elif axis == "horizontal":
        col, comp, F = 0, 1, np.array([[1.0, 0.0, 0.0], [0.0, -1.0, H - 1.0], [0.0, 0.0, 1.0]])
    else:
        raise ValueError(f"flip_profile: axis must be 'vertical' or 'horizontal', got {axis!r}")
    grad = np.flip(profile.gradient, axis=col).copy()
    grad[..., comp] *= -1.0  # d/dx changes sign when x is mirrored
    return replace(
        profile,
        contact_mask=np.flip(profile.contact_mask, axis=col).copy(),
        edge_mask=np.flip(profile.edge_mask, axis=col).copy(),
        height_mm=np.flip(profile.height_mm, axis=col).copy(),
        gradient=grad,
        rgb=None if profile.rgb is None else np.flip(profile.rgb, axis=col).copy(),
        # new pixel p' = F p, so the pixel -> fragment map becomes pose @ F^-1 (F is its own inverse)
        pose=None if profile.pose is None else profile.pose @ F,
        meta={**profile.meta, "flipped": axis},
    )


def complement_gradients(contour: FusedContour) -> FusedContour:
    """The fragment-frame counterpart of the flip: negate the tactile gradient samples."""
    return FusedContour(contour.points_mm, contour.source, contour.height_mm, -contour.gradient,
                        contour.profile_index, list(contour.alignments))
