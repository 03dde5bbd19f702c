"""Planar FK/IK of the 3-joint arm: IK∘FK identity, Jacobian vs finite differences, §2.5.4 goal transform."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tactrl.primitives import JACO_LINKS_M, KinematicsError, PlanarArm


@pytest.fixture
def arm() -> PlanarArm:
    return PlanarArm()


def random_joints(arm: PlanarArm, n: int, seed: int = 0) -> np.ndarray:
    """Joint angles inside the limits on the elbow branch ``arm.elbow`` (q2 away from 0, the branch switch)."""
    rng = np.random.default_rng(seed)
    lim = arm.limits
    q = rng.uniform(lim[:, 0], lim[:, 1], size=(n, 3))
    q[:, 1] = arm.elbow * rng.uniform(0.05, lim[1, 1], size=n)
    return q


def test_ik_of_fk_is_the_identity_on_the_workspace(arm):
    q = random_joints(arm, 5000)
    back = arm.ik(arm.fk(q))
    # closed form in float64: errors are rounding only (1e-9 rad ~ 1 nm at 1 m)
    np.testing.assert_allclose(back, q, atol=1e-9)


def test_fk_of_ik_reaches_the_pose_on_both_branches():
    for elbow in (1, -1):
        arm = PlanarArm(elbow=elbow)
        q = random_joints(arm, 2000, seed=1)
        pose = arm.fk(q)
        np.testing.assert_allclose(arm.fk(arm.ik(pose)), pose, atol=1e-9)


def test_fk_matches_an_independent_chain_of_homogeneous_transforms(arm):
    q = random_joints(arm, 50, seed=2)
    for qi in q:
        T = np.eye(3)
        T[:2, 2] = arm.shoulder
        for angle, length in zip(qi, arm.lengths):
            c, s = math.cos(angle), math.sin(angle)
            T = T @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ np.array([[1, 0, length], [0, 1, 0], [0, 0, 1]])
        pose = arm.fk(qi)
        np.testing.assert_allclose(pose[:2], T[:2, 2], atol=1e-12)
        assert math.isclose(math.atan2(T[1, 0], T[0, 0]), math.atan2(math.sin(pose[2]), math.cos(pose[2])), abs_tol=1e-12)


def test_jacobian_matches_central_finite_differences(arm):
    q = random_joints(arm, 20, seed=3)
    h = 1e-6
    J = arm.jacobian(q)
    for j in range(3):
        dq = np.zeros(3)
        dq[j] = h
        fd = (arm.fk(q + dq) - arm.fk(q - dq)) / (2 * h)
        np.testing.assert_allclose(J[:, :, j], fd, atol=1e-8)  # O(h^2) truncation ~ 1e-12, rounding ~ 1e-10


def test_goal_to_joints_keeps_the_fixed_gripper_height(arm):
    # §2.5.4: sampled goal y at one height z_g and a fixed final orientation
    y = np.linspace(-0.25, -0.12, 14)
    q = arm.goal_to_joints(y, z_goal_m=0.20, phi_goal_rad=math.radians(245))
    pose = arm.fk(q)
    np.testing.assert_allclose(pose[:, 0], y, atol=1e-9)
    np.testing.assert_allclose(pose[:, 1], 0.20, atol=1e-9)
    np.testing.assert_allclose(np.angle(np.exp(1j * (pose[:, 2] - math.radians(245)))), 0.0, atol=1e-9)
    assert arm.within_limits(q).all()


def test_default_links_are_jaco_lengths():
    assert PlanarArm().link_lengths_m == pytest.approx(JACO_LINKS_M)
    assert sum(JACO_LINKS_M[:2]) == pytest.approx(0.7211)


def test_when_pose_is_out_of_reach_expect_kinematics_error(arm):
    far = np.array([arm.shoulder[0] + 2.0, arm.shoulder[1], 0.0])
    with pytest.raises(KinematicsError, match="out of reach"):
        arm.ik(far)


def test_when_solution_is_past_a_joint_limit_expect_kinematics_error_naming_the_joint(arm):
    pose = arm.fk(np.array([0.5, 0.5, math.radians(124.0)]))  # only reachable with J6 past its 115 deg
    with pytest.raises(KinematicsError, match="J6"):
        arm.ik(pose)


def test_when_link_lengths_are_bad_expect_error_naming_the_field():
    with pytest.raises(ValueError, match="link_lengths_m"):
        PlanarArm(link_lengths_m=[0.4, -0.3, 0.2])
