"""Ground truth of the simulated rig: how well the placed fragments re-form the intact object."""

from __future__ import annotations

import numpy as np

from hardware.sim.scene import SimScene
from hardware.transforms import invert, rotation_angle


def relative_pose_errors(scene: SimScene, anchor: str) -> dict[str, dict[str, float]]:
    """Per fragment: error of its pose relative to ``anchor`` against the intact object's (to_parent).

    Only the in-plane part matters for fragments lying flat: translation error in mm (x, y) and
    rotation error in degrees.
    """
    A = scene.fragments[anchor]
    out = {}
    for fid, f in scene.fragments.items():
        if fid == anchor:
            continue
        actual = invert(A.pose) @ f.pose
        truth = invert(A.to_parent) @ f.to_parent
        D = invert(truth) @ actual
        out[fid] = {"translation_mm": float(np.linalg.norm(D[:2, 3]) * 1000.0),
                    "rotation_deg": float(np.degrees(rotation_angle(D[:3, :3])))}
    return out
