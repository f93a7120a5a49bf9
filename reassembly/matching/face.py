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
from scipy.spatial import cKDTree

from reassembly.face_agreement import FaceScore, any_facing, face_score, facing_transform, patch_agreements
from reassembly.face_match import FaceConfig, FacePatch


@dataclass
class FaceEvidence:
    """Face patches of fragment A and fragment B (each in its own fragment frame, mm)."""

    a: Sequence[FacePatch]
    b: Sequence[FacePatch]
    config: FaceConfig = field(default_factory=FaceConfig)
    min_ncc: float = 0.3  # patch agreements below this do not steer the slide
    # Each agreement's slide, gap and gap slope are measurements with an error (two presses' pose
    # errors); the outline's own pose has one too. ``refine`` fits the move to both by weighted least
    # squares: the press sigmas weight the measurements, the outline sigmas the prior.
    outline_slide_sigma_mm: float = 0.5
    outline_rot_sigma_deg: float = 1.0
    press_pose_sigma_mm: float = 0.3
    press_pose_sigma_deg: float = 1.0
    use_gap: bool = True  # the recess fixes the pose across the face
    use_gap_slope: bool = True  # ... and the gap's turn along it the rotation
    # Pose proposals from the faces alone (``hypotheses``): patch pairs put face to face, slid along
    # the edge by up to ``propose_slide_mm``, that agree at least ``propose_min_ncc``. The matcher sets the
    # slide from ``MatchConfig.face_propose_slide_mm`` (why 9 mm: there).
    propose_slide_mm: float = 9.0
    propose_min_ncc: float = 0.5
    propose_top: int = 6
    # hypotheses() depends only on the patches and the settings above; the junction search and the
    # segment search of one pair both ask for them.
    _hypotheses: list[np.ndarray] | None = field(default=None, init=False, repr=False, compare=False)
    # score() by transform: the winner's score is asked for again by ``refine`` (pairwise._face_refined).
    _scores: dict[bytes, FaceScore] = field(default_factory=dict, init=False, repr=False, compare=False)
    _touched: dict[str, cKDTree | None] = field(default_factory=dict, init=False, repr=False, compare=False)

    def __bool__(self) -> bool:
        return bool(self.a) and bool(self.b)

    def score(self, T_ab: np.ndarray) -> FaceScore:
        key = np.asarray(T_ab, dtype=np.float64).tobytes()
        if key not in self._scores:
            self._scores[key] = face_score(self.a, self.b, T_ab, self.config)
        return self._scores[key]

    def turned_away(self, T_ab: np.ndarray, contact_a: np.ndarray, contact_b: np.ndarray, min_touched: float,
                    tol_mm: float) -> bool:
        """Whether ``T_ab`` brings touched break together with no pressed face of A facing one of B's.

        ``contact_a`` / ``contact_b``: the contact's points in A's and B's own frames. True when at least
        ``min_touched`` of them lie within ``tol_mm`` of touched columns on both fragments while no patch
        pair passes the facing tests (opposed normals, gap across, overlap along): both faces were
        pressed there, so a mate's patches would face each other.
        """
        if len(contact_a) == 0 or any_facing(self.a, self.b, T_ab, self.config):
            return False
        for side, pts, patches in (("a", contact_a, self.a), ("b", contact_b, self.b)):
            if side not in self._touched:
                tp = [p.touched_points_mm() for p in patches]
                tp = [q for q in tp if len(q)]
                self._touched[side] = cKDTree(np.vstack(tp)) if tp else None
            tree = self._touched[side]
            if tree is None:
                return False
            d, _ = tree.query(np.asarray(pts, dtype=np.float64), k=1)
            if float(np.mean(d <= tol_mm)) < min_touched:
                return False
        return True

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
            # One A patch against all of B's in one batch (``patch_agreements``: the FFT shape is A's, so
            # its pairs share their FFT calls; the agreements are those of comparing pair by pair).
            partners = [(pb, facing_transform(pa, pb)) for pb in self.b]
            ags = patch_agreements(pa, partners, self.config, search_s_mm=self.propose_slide_mm)
            for (_, T), ag in zip(partners, ags, strict=True):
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

    def misfit(self, T_ab: np.ndarray) -> float | None:
        """How far the agreeing patches say ``T_ab`` is off: the weighted mean of each agreement's slide
        squared plus its gap squared (mm^2), over the agreements ``refine`` uses; None without any.

        This, not the face score, tells whether ``refine`` moved the pose the right way: the score is a
        mean NCC over whichever patch pairs face each other, and that set changes with the pose (demo
        tuning seed 102: 0.77 at a pose 1.4 mm / 2.1 deg off with gaps of up to 2.4 mm, 0.62 at the truth)."""
        keep = [ag for _, _, ag in self.score(T_ab).agreements if ag.ncc >= self.min_ncc]
        if not keep:
            return None
        w = np.array([ag.ncc * ag.overlap_mm2 for ag in keep])
        e = np.array([ag.shift_s_mm**2 + (ag.gap_mm**2 if self.use_gap and ag.gap_mm is not None else 0.0)
                      for ag in keep])
        return float((w * e).sum() / w.sum())

    def refine(self, T_ab: np.ndarray, fs: FaceScore | None = None) -> np.ndarray:
        """``T_ab`` corrected by what the agreeing patches measure of B's pose against A's.

        Each agreement of a patch pair measures, where the two patches overlap: the slide along A's edge
        that lines the reliefs up, and, where both patches carry their recess, how far B's face lies
        into A's across the edge (the gap) and how that gap turns along it. A small rigid move of B
        (translation and rotation about the agreements' middle) is fitted to these by weighted least
        squares, each measurement weighted by its noise (two presses' pose errors each) against the
        outline's own uncertainty as a prior. Without recess this is the slide along the face alone.
        """
        fs = fs if fs is not None else self.score(T_ab)
        keep = [(self.a[i], ag) for i, _, ag in fs.agreements if ag.ncc >= self.min_ncc]
        if not keep:
            return T_ab
        w_ag = np.array([ag.ncc * ag.overlap_mm2 for _, ag in keep])
        q = np.array([pa.centre_mm + (ag.s_mid_mm or 0.0) * pa.axis for pa, ag in keep])
        c0 = (w_ag[:, None] * q).sum(axis=0) / w_ag.sum()
        var_press = 2.0 * self.press_pose_sigma_mm**2  # two presses' pose errors per agreement
        rows, rhs, inv_var = [], [], []
        for (pa, ag), qi in zip(keep, q, strict=True):
            d = qi - c0
            lever = np.array([-d[1], d[0]])  # displacement at qi per radian of rotation about c0
            rows.append([pa.axis[0], pa.axis[1], float(pa.axis @ lever)])
            rhs.append(-ag.shift_s_mm)
            inv_var.append(1.0 / var_press)
            if self.use_gap and ag.gap_mm is not None:
                rows.append([pa.normal[0], pa.normal[1], float(pa.normal @ lever)])
                rhs.append(-ag.gap_mm)
                inv_var.append(1.0 / var_press)
            if self.use_gap_slope and ag.gap_slope is not None:
                turn = float(np.array([-pa.axis[1], pa.axis[0]]) @ pa.normal)
                rows.append([0.0, 0.0, 1.0])
                rhs.append(-ag.gap_slope / turn if abs(turn) > 0.5 else 0.0)
                inv_var.append(1.0 / (2.0 * np.radians(self.press_pose_sigma_deg) ** 2))
        A, y, wv = np.asarray(rows), np.asarray(rhs), np.asarray(inv_var)
        prior = np.diag([1.0 / self.outline_slide_sigma_mm**2] * 2 + [1.0 / np.radians(self.outline_rot_sigma_deg)**2])
        N = A.T @ (wv[:, None] * A) + prior
        x = np.linalg.solve(N, A.T @ (wv * y))
        cap = self.config.search_s_mm
        tx, ty = np.clip(x[:2], -cap, cap)
        phi = float(np.clip(x[2], -np.radians(3.0), np.radians(3.0)))
        c, s_ = np.cos(phi), np.sin(phi)
        Rm = np.array([[c, -s_], [s_, c]])
        M = np.eye(3)  # rotate about c0 by phi, then translate
        M[:2, :2] = Rm
        M[:2, 2] = c0 - Rm @ c0 + np.array([tx, ty])
        return M @ np.asarray(T_ab, dtype=float)


def _angle(T: np.ndarray) -> float:
    return float(np.degrees(np.arctan2(T[1, 0], T[0, 0])))
