"""Tactile reconstruction (paper IV.B): photometric stereo + DCT Poisson on GelSight Mini frames.

numpy / scipy / OpenCV only.  Conventions: x along columns, y along rows, H positive into the
gel, normal n ~ (-dH/dx, -dH/dy, 1); see docs/tactile.md.
"""

# The CLI lives in reconstruct_cli.py: a submodule named "reconstruct" would replace the
# package attribute ``reconstruct`` (the function) as soon as anything imported it.
from reassembly.tactile.calibration import (
    Calibration,
    calibrate_from_ball_presses,
    default_calibration,
    detect_contact_circle,
    normalised_difference,
    resolve_calibration,
    shipped_calibration,
)
from reassembly.tactile.errors import TactileInputError
from reassembly.tactile.figure import profile_figure, save_profile_npz, write_profile_figure
from reassembly.tactile.masks import edge_mask, threshold_contact
from reassembly.tactile.photometric import photometric_stereo
from reassembly.tactile.pipeline import reconstruct
from reassembly.tactile.poisson import poisson_dct

__all__ = [
    "Calibration",
    "TactileInputError",
    "calibrate_from_ball_presses",
    "default_calibration",
    "detect_contact_circle",
    "edge_mask",
    "normalised_difference",
    "photometric_stereo",
    "poisson_dct",
    "profile_figure",
    "reconstruct",
    "resolve_calibration",
    "save_profile_npz",
    "shipped_calibration",
    "threshold_contact",
    "write_profile_figure",
]
