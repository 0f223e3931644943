"""Rigid transforms against Pinocchio's, near and at pi included."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from skills.transforms import rotvec, rotvec_matrix

ROTVEC_ATOL = 1e-9  # [rad]
SEED = 7


def _rotations():
    """Random rotations, and ones within 1e-4 rad of pi and at pi, about random axes."""
    rng = np.random.default_rng(SEED)
    axes = rng.normal(size=(40, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate(
        [rng.uniform(0, np.pi, 10), np.pi - rng.uniform(1e-9, 1e-4, 20), np.full(10, np.pi)]
    )
    cases = [(axis, angle) for axis, angle in zip(axes, angles, strict=True)]
    cases.append((np.array([0.6, -0.8, 0.0]), np.pi - 5e-5))  # the case found in review
    return cases


@pytest.mark.parametrize(("axis", "angle"), _rotations())
def test_rotvec_is_pinocchios_log3(axis, angle):
    R = pin.exp3(axis * angle)
    w = rotvec(R)
    expected = pin.log3(R)
    if np.pi - angle > 1e-9:  # short of pi the rotation vector is unique
        np.testing.assert_allclose(w, expected, atol=ROTVEC_ATOL)
    else:  # at pi, +-pi u are the same rotation
        assert np.linalg.norm(w) == pytest.approx(np.pi, abs=ROTVEC_ATOL)
        np.testing.assert_allclose(np.abs(w), np.abs(expected), atol=ROTVEC_ATOL)
    np.testing.assert_allclose(rotvec_matrix(w), R, atol=1e-9)
