"""Demonstration families of §2.4.3 as 50 Hz joint trajectories, and the policy that plays them."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from tactrl.envs import PageWorldParams
from tactrl.primitives import FAMILIES, DemoParams, FlipGeometry, TrajectoryPolicy, make_demonstrations


def setup(page: str = "small"):
    w = PageWorldParams(page=page)
    return FlipGeometry(w.spine_yz_m, w.page_width_m, w.grasp_inset_m), w.arm


@pytest.mark.parametrize("page", ["small", "large"])
@pytest.mark.parametrize("family", FAMILIES)
def test_demos_are_feasible_50hz_joint_trajectories_from_home(family, page):
    geom, arm = setup(page)
    demos = make_demonstrations(family, 15, geom, arm, seed=4)
    for demo in demos:
        assert demo.rate_hz == pytest.approx(50.0)  # §2.5.2: kinesthetic data at 50 Hz
        assert arm.within_limits(demo.joints).all()
        np.testing.assert_allclose(arm.fk(demo.joints[0]), geom.home_pose, atol=1e-9)
        np.testing.assert_allclose(arm.fk(demo.joints), demo.poses, atol=1e-9)  # IK of every pose
        # a human-like smooth path: no joint moves more than 3 rad/s (the env's safety clip)
        assert np.abs(np.diff(demo.joints, axis=0)).max() * 50 < 3.0


def test_families_have_their_shapes():
    geom, arm = setup()
    c = np.asarray(geom.spine_yz_m)
    r0 = geom.grasp_radius_m
    semi, warp, aggr = (make_demonstrations(f, 5, geom, arm, seed=0) for f in FAMILIES)
    for d in semi:
        rad = np.linalg.norm(d.poses[:, :2] - c, axis=1)
        assert rad.max() < r0 + 0.005 and rad[len(rad) // 2] > 0.9 * r0  # ~ page width (§2.4.3)
    for d in warp:
        height = d.poses[:, 1] - c[1]
        assert height.max() < 0.45 * r0  # too flat: mostly parallel to the support
    for d in aggr:
        t = d.t_s
        early = t <= 0.45
        out = d.poses[early, 0].max() - (c[0] + r0)
        up = d.poses[early, 1].max() - c[1]
        assert 0.03 < out < 0.05 and 0.04 < up < 0.06  # the yank: +40 mm out, +50 mm up in ~0.4 s


def test_demos_are_reproducible_under_a_seed_and_vary_between_seeds():
    geom, arm = setup()
    a = make_demonstrations("semi_circular", 3, geom, arm, seed=11)
    b = make_demonstrations("semi_circular", 3, geom, arm, seed=11)
    c = make_demonstrations("semi_circular", 3, geom, arm, seed=12)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.joints, y.joints)
    assert not np.allclose(a[0].joints[:100], c[0].joints[:100])
    assert not np.allclose(a[0].joints[:100], a[1].joints[:100])  # variability within a family


def test_trajectory_policy_interpolates_one_step_ahead_and_holds_the_end():
    t = np.array([0.0, 0.02, 0.04])
    q = np.array([[0.0, 1.0, 2.0], [0.2, 1.2, 2.4], [0.4, 1.4, 2.8]])
    pol = TrajectoryPolicy(t, q, lead_s=0.01)
    td = TensorDict({("time", "sim"): torch.tensor([[0.0], [0.01], [0.5]], dtype=torch.float64)}, batch_size=[3])
    out = pol(td)["action"]
    expected = np.stack([np.interp([0.01, 0.02, 0.04], t, q[:, j]) for j in range(3)], -1)
    np.testing.assert_allclose(out.numpy(), expected, atol=1e-6)


def test_when_demo_ranges_are_inverted_expect_error_naming_the_field():
    with pytest.raises(ValueError, match="DemoParams.kappa"):
        DemoParams(kappa=(0.6, 0.4))


def test_when_family_is_unknown_expect_value_error():
    geom, arm = setup()
    with pytest.raises(ValueError, match="family"):
        make_demonstrations("sloppy", 1, geom, arm, seed=0)
