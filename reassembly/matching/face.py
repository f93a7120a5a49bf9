"""The fracture-face term of the pair score: side-press relief that interlocks only for true mates.

``FaceEvidence`` holds both fragments' face patches (``reassembly.face_match``) and gives, for any pair
transform the matcher considers, the face score and the slide along the touched faces that makes the
reliefs coincide. The matcher mixes the score into S(T) with ``MatchConfig.face_weight`` and, for the
winner, applies the slide (``refine``): the camera fixes the pose to a pixel or so, the relief to a
tenth of a millimetre along the face.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from reassembly.face_match import FaceConfig, FacePatch, FaceScore, face_score


@dataclass
class FaceEvidence:
    """Face patches of fragment A and fragment B (each in its own fragment frame, mm)."""

    a: Sequence[FacePatch]
    b: Sequence[FacePatch]
    config: FaceConfig = field(default_factory=FaceConfig)
    min_ncc: float = 0.3  # patch agreements below this do not steer the slide
    # The slide is a measurement with an error (each press carries the robot's pose error, and the
    # agreements scatter); the outline's own pose has one too. The refinement takes the touch slide
    # weighted by var_outline / (var_outline + var_touch), like the rim slide (rim.rim_centred).
    outline_slide_sigma_mm: float = 0.5
    press_pose_sigma_mm: float = 0.3

    def __bool__(self) -> bool:
        return bool(self.a) and bool(self.b)

    def score(self, T_ab: np.ndarray) -> FaceScore:
        return face_score(self.a, self.b, T_ab, self.config)

    def refine(self, T_ab: np.ndarray, fs: FaceScore | None = None) -> np.ndarray:
        """``T_ab`` moved by the least-squares translation that the agreeing patches' slides ask for.

        Each agreement says: B's relief lines up with A's when B moves by -shift along A's edge axis
        (and the face normal is left to the outline: a slide across the face changes no relief).
        """
        fs = fs if fs is not None else self.score(T_ab)
        rows, rhs, w = [], [], []
        for i, _, ag in fs.agreements:
            if ag.ncc < self.min_ncc:
                continue
            rows.append(self.a[i].axis)
            rhs.append(-ag.shift_s_mm)
            w.append(ag.ncc * ag.overlap_mm2)
        if not rows:
            return T_ab
        axes, shifts, w = np.asarray(rows), np.asarray(rhs), np.asarray(w)
        sw = np.sqrt(w)
        # Minimum-norm solution: with all faces parallel only the along-face component is fixed.
        t, *_ = np.linalg.lstsq(axes * sw[:, None], shifts * sw, rcond=1e-3)
        n = len(shifts)
        scatter = float((w * (axes @ t - shifts) ** 2).sum() / w.sum()) if n > 1 else 0.0
        var_touch = (scatter + 2.0 * self.press_pose_sigma_mm**2) / n  # two presses' pose errors per agreement
        gain = self.outline_slide_sigma_mm**2 / (self.outline_slide_sigma_mm**2 + var_touch)
        out = np.array(T_ab, dtype=float, copy=True)
        out[:2, 2] += gain * t
        return out
