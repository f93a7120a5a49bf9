"""Finger and sensor frames on the gripper (shared by the runtime and the simulated rig).

TCP frame: origin midway between the two gel centres, z along the tool (down when the tool
points at the table), the fingers close along ``closing_axis``.  Each GelSight sensor frame
follows datagen.tactile_sim's convention: x = image columns, y = image rows, z = the pressing
direction (from the gel into the object).  ``sensor_to_finger`` (calibrated, hardware.calibration)
refines the nominal pad frame.
"""

from __future__ import annotations

import numpy as np

from hardware.transforms import make_pose

SIDES = ("left", "right")


def nominal_finger_in_tcp(side: str, opening: float, stroke_m: float,
                          closing_axis: tuple[float, float, float] = (0.0, 1.0, 0.0)) -> np.ndarray:
    """Pose of a finger's nominal pad frame in the TCP frame at normalised ``opening``.

    The left finger sits at +closing_axis * gap / 2 and presses towards -closing_axis (and the
    right one mirrored); image x runs along the TCP x axis projected on the pad, rows down the tool.
    """
    if side not in SIDES:
        raise ValueError(f"side: must be one of {SIDES}, got {side!r}")
    ax = np.asarray(closing_axis, dtype=np.float64)
    ax /= np.linalg.norm(ax)
    sign = 1.0 if side == "left" else -1.0
    ez = -sign * ax  # press direction: towards the other finger
    down = np.array([0.0, 0.0, 1.0])  # tool z
    ex = np.cross(down, ez)  # keeps x horizontal when the tool points down
    ex /= np.linalg.norm(ex)
    ey = np.cross(ez, ex)
    return make_pose(np.stack([ex, ey, ez], axis=1), sign * ax * opening * stroke_m / 2.0)
