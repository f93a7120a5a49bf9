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

from reassembly.face_match import FaceConfig, FacePatch, FaceScore, face_score, facing_transform, patch_agreement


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
    # Pose proposals from the faces alone (``hypotheses``): patch pairs put face to face, slid along
    # the edge by up to ``propose_slide_mm``, that agree at least ``propose_min_ncc``.
    propose_slide_mm: float = 6.0
    propose_min_ncc: float = 0.5
    propose_top: int = 6
    # hypotheses() depends only on the patches and the settings above; the junction search and the
    # segment search of one pair both ask for them.
    _hypotheses: list[np.ndarray] | None = field(default=None, init=False, repr=False, compare=False)

    def __bool__(self) -> bool:
        return bool(self.a) and bool(self.b)

    def score(self, T_ab: np.ndarray) -> FaceScore:
        return face_score(self.a, self.b, T_ab, self.config)

    def hypotheses(self) -> list[np.ndarray]:
        """Pair transforms (B mm -> A mm) proposed by the faces: every patch pair of A and B put face to
        face and slid along the edge to its best agreement, the strongest ``propose_top`` first.

        The outline proposes poses from shape, which fails where the broken outline is smooth or the
        mask is noisy; a relief that interlocks at one slide proposes the pose on its own, to the
        robot's pose error. The matcher refines and scores these like any other candidate.
        """
        if self._hypotheses is None:
            self._hypotheses = self._propose()
        return [T.copy() for T in self._hypotheses]

    def _propose(self) -> list[np.ndarray]:
        found: list[tuple[float, np.ndarray]] = []
        for pa in self.a:
            for pb in self.b:
                T = facing_transform(pa, pb)
                ag = patch_agreement(pa, pb, T, self.config, search_s_mm=self.propose_slide_mm)
                if ag is None or ag.ncc < self.propose_min_ncc:
                    continue
                T = T.copy()
                T[:2, 2] -= ag.shift_s_mm * pa.axis  # B slid along A's edge to where the reliefs agree
                found.append((ag.ncc * ag.overlap_mm2, T))
        found.sort(key=lambda x: -x[0])
        out: list[np.ndarray] = []
        for _, T in found:  # one proposal per pose: patches of one shared face all propose about the same
            if all(abs(_angle(T) - _angle(U)) > 2.0 or np.linalg.norm(T[:2, 2] - U[:2, 2]) > 1.5 for U in out):
                out.append(T)
            if len(out) >= self.propose_top:
                break
        return out

    def refine(self, T_ab: np.ndarray, fs: FaceScore | None = None) -> np.ndarray:
        """``T_ab`` moved along the shared face by the slide the agreeing patches ask for.

        Each agreement says: B's relief lines up with A's when B moves by -shift along A's edge axis.
        The move across the face is left to the outline (a slide across the face changes no relief),
        and the slide is weighted against the outline's own uncertainty and capped at the search range.
        """
        fs = fs if fs is not None else self.score(T_ab)
        keep = [(self.a[i].axis, ag) for i, _, ag in fs.agreements if ag.ncc >= self.min_ncc]
        if not keep:
            return T_ab
        # One slide along the shared face: the agreeing patches' axes, signs aligned to the best one's.
        # (A 2D least-squares fit over near-parallel axes is ill-conditioned: it turned 1 mm slides into
        # 2-5 mm moves across the face in exp5's quick run.)
        ref = max(keep, key=lambda k: k[1].ncc * k[1].overlap_mm2)[0]
        shifts, w = [], []
        for axis, ag in keep:
            c = float(axis @ ref)
            if abs(c) < np.cos(np.radians(self.config.max_axis_deg)):
                continue  # another face: its slide is not along this one
            shifts.append(-ag.shift_s_mm * np.sign(c))
            w.append(ag.ncc * ag.overlap_mm2)
        shifts_a, w_a = np.asarray(shifts), np.asarray(w)
        slide = float((w_a * shifts_a).sum() / w_a.sum())
        n = len(shifts_a)
        scatter = float((w_a * (shifts_a - slide) ** 2).sum() / w_a.sum()) if n > 1 else 0.0
        var_touch = (scatter + 2.0 * self.press_pose_sigma_mm**2) / n  # two presses' pose errors per agreement
        gain = self.outline_slide_sigma_mm**2 / (self.outline_slide_sigma_mm**2 + var_touch)
        slide = float(np.clip(gain * slide, -self.config.search_s_mm, self.config.search_s_mm))
        out = np.array(T_ab, dtype=float, copy=True)
        out[:2, 2] += slide * ref
        return out


def _angle(T: np.ndarray) -> float:
    return float(np.degrees(np.arctan2(T[1, 0], T[0, 0])))
