"""UR5 forward / inverse kinematics from the published DH parameters."""
from __future__ import annotations

import numpy as np

from hardware.sim.kinematics import fk, ik, ik_all


def test_zero_pose_matches_dh_geometry():
    T = fk(np.zeros(6))
    # Stretched along -x: a2 + a3; y = -(d4 + d6); z = d1 - d5.
    np.testing.assert_allclose(T[:3, 3], [-0.81725, -0.19145, -0.005491], atol=1e-6)


def test_fk_ik_round_trip(rng):
    for _ in range(200):
        q = rng.uniform(-np.pi, np.pi, 6)
        T = fk(q)
        sols = ik_all(T)
        assert sols, q
        for s in sols:
            np.testing.assert_allclose(fk(s), T, atol=1e-8)
        best = ik(T, q)
        np.testing.assert_allclose(best, q, atol=1e-6)  # nearest the seed is the original


def test_ik_respects_limits_and_reach():
    T = fk(np.array([0.3, -1.2, 1.4, -1.8, -1.57, 0.2]))
    lo, hi = np.full(6, -np.pi), np.array([np.pi, 0.0, np.pi, np.pi, np.pi, np.pi])
    q = ik(T, np.zeros(6), joint_min=lo, joint_max=hi)
    assert q is not None and q[1] <= 0.0 and np.all(q >= lo)
    far = np.eye(4)
    far[:3, 3] = [1.5, 0.0, 0.3]
    assert ik(far) is None
