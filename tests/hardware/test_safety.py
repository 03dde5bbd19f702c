"""The safety layer: limits validated at construction, clamp-and-flag, non-finite commands held, watchdog."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
import torch

from tactrl.hardware import (
    CableLimits, LimitError, NonFiniteCommandError, PageLimits, SafetyLayer, Watchdog,
)

CABLE_POSITIVE = ["max_speed_m_per_s", "max_accel_m_per_s2", "d_min_m", "d_max_m", "watchdog_s"]
PAGE_POSITIVE = ["max_joint_speed_rad_per_s", "max_joint_accel_rad_per_s2", "watchdog_s"]


@pytest.mark.parametrize("cls,name", [(CableLimits, n) for n in CABLE_POSITIVE] + [(PageLimits, n) for n in PAGE_POSITIVE])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -0.05, 0.0, "fast"])
def test_when_a_limit_is_nan_negative_or_zero_expect_error_naming_the_field(cls, name, bad):
    with pytest.raises(LimitError, match=rf"{cls.__name__}\.{name}") as err:
        cls(**{name: bad})
    assert err.value.context["field"] == f"{cls.__name__}.{name}"


@pytest.mark.parametrize("kw,named", [
    (dict(d_min_m=0.3, d_max_m=0.2), "d_min_m"), (dict(alpha_min_deg=10.0, alpha_max_deg=-10.0), "alpha_min_deg"),
    (dict(alpha_min_deg=math.nan), "alpha_min_deg"), (dict(alpha_max_deg=-math.inf), "alpha_max_deg"),
    (dict(alpha_max_deg=200.0), "alpha_max_deg"),
])
def test_when_cable_limits_are_not_ordered_or_not_finite_expect_error_naming_the_field(kw, named):
    with pytest.raises(LimitError, match=named):
        CableLimits(**kw)


@pytest.mark.parametrize("kw,named", [
    (dict(joint_low_rad=[0.0, 0.0, math.nan]), r"joint_low_rad\[2\]"),
    (dict(joint_low_rad=[0.0, 1.0, 0.0], joint_high_rad=[1.0, 0.5, 1.0]), r"joint_low_rad\[1\]"),
    (dict(joint_high_rad=[1.0, 1.0]), "joint_high_rad"),
])
def test_when_joint_limits_are_not_ordered_or_not_finite_expect_error_naming_the_field(kw, named):
    with pytest.raises(LimitError, match=named):
        PageLimits(**kw)


def test_when_limits_come_through_hydra_as_nan_expect_the_same_error():
    """A NaN written in a YAML or an override (``env.limits.max_speed_m_per_s=nan``) never disables a clamp."""
    from omegaconf import OmegaConf

    from tactrl.config import HardwareCableEnvConfig

    cfg = OmegaConf.structured(HardwareCableEnvConfig)
    with pytest.raises(Exception, match="max_speed_m_per_s"):
        cfg.limits.max_speed_m_per_s = float("nan")
        OmegaConf.to_object(cfg.limits)


def cable_layer(**kw) -> SafetyLayer:
    return SafetyLayer.for_cable(CableLimits(**kw), step_s=0.2)


@pytest.mark.parametrize("bad", [[math.nan, 0.0], [0.0, math.inf], [-math.inf, 1.0], [0.01, 0.01, 0.0]])
def test_when_command_is_nan_inf_or_misshaped_expect_typed_error_and_zero_velocity_held(bad):
    layer = cable_layer()
    layer.reset(np.array([0.25, 0.0]))
    layer.filter(np.array([0.03, 0.0]), np.array([0.25, 0.0]))
    with pytest.raises(NonFiniteCommandError, match="'action'"):
        layer.filter(np.array(bad), np.array([0.25, 0.0]))
    assert np.array_equal(layer.hold(), np.zeros(2))
    # the next command ramps up from rest: the acceleration limit counts from zero
    out = layer.filter(np.array([0.05, 0.0]), np.array([0.25, 0.0]))
    assert np.linalg.norm(out.command) <= 0.5 * 0.2 + 1e-12


@pytest.mark.parametrize("bad", [torch.tensor([True, False]), torch.tensor([1, 0]), np.array([1, 0], dtype=np.int32)])
def test_when_command_is_bool_or_integer_expect_typed_error_naming_the_dtype_and_zero_velocity_held(bad):
    layer = cable_layer()
    layer.reset(np.array([0.25, 0.0]))
    layer.filter(np.array([0.03, 0.0]), np.array([0.25, 0.0]))
    # as the sim envs refuse it: True would otherwise be sent as 1 m/s (clipped to full speed)
    with pytest.raises(NonFiniteCommandError, match=r"'action' must be a floating-point tensor, got dtype .*(bool|int)"):
        layer.filter(bad, np.array([0.25, 0.0]))
    assert np.array_equal(layer.hold(), np.zeros(2))


@pytest.mark.parametrize("dtype", [torch.bfloat16, torch.float16])
def test_when_command_is_a_narrow_float_expect_it_filtered_like_float32(dtype):
    layer = cable_layer()
    layer.reset(np.array([0.25, 0.0]))
    out = layer.filter(torch.tensor([0.03, 0.0], dtype=dtype), np.array([0.25, 0.0]))
    want = cable_layer()
    want.reset(np.array([0.25, 0.0]))
    expect = want.filter(torch.tensor([0.03, 0.0], dtype=dtype).double().numpy(), np.array([0.25, 0.0]))
    assert np.array_equal(out.command, expect.command)


def test_when_position_target_is_nan_expect_the_last_safe_target_held():
    layer = SafetyLayer.for_page(PageLimits(), step_s=0.01)
    q0 = np.array([1.0, -0.5, 0.3])
    layer.reset(q0)
    q1 = layer.filter(q0 + 0.01, q0).command
    with pytest.raises(NonFiniteCommandError):
        layer.filter(torch.tensor([math.nan, 0.0, 0.0]), q1)
    assert np.array_equal(layer.hold(), q1)


def test_when_command_exceeds_the_speed_limit_expect_it_clipped_and_flagged():
    layer = cable_layer(max_accel_m_per_s2=100.0)
    p = np.array([0.26, 0.0])
    layer.reset(p)
    out = layer.filter(np.array([0.0, 0.2]), p)  # 20 cm/s against a 5 cm/s bound
    assert out.flags["clipped"] and not out.flags["projected"]
    assert np.linalg.norm(out.command) == pytest.approx(0.05)
    assert out.command[0] == pytest.approx(0.0, abs=1e-12)  # direction kept


def test_when_command_changes_faster_than_the_acceleration_limit_expect_a_ramp_flagged():
    layer = cable_layer(max_accel_m_per_s2=0.1)  # 2 cm/s per 0.2 s step
    p = np.array([0.26, 0.0])
    layer.reset(p)
    speeds = []
    for _ in range(4):
        out = layer.filter(np.array([0.0, 0.05]), p)
        speeds.append(np.linalg.norm(out.command))
    assert speeds == pytest.approx([0.02, 0.04, 0.05, 0.05])
    assert layer.filter(np.array([0.0, -0.05]), p).flags["accel_limited"]  # reversing: 10 cm/s change


def test_when_commands_are_random_expect_the_workspace_never_left_within_the_horizon():
    """Any command, from anywhere inside: the straight path over step + watchdog stays in the sector."""
    rng = np.random.default_rng(0)
    lim = CableLimits(max_accel_m_per_s2=100.0)
    layer = SafetyLayer.for_cable(lim, step_s=0.2)
    ws = layer.workspace
    projected = 0
    for _ in range(2000):
        d = rng.uniform(lim.d_min_m, lim.d_max_m)
        a = math.radians(rng.uniform(lim.alpha_min_deg, lim.alpha_max_deg))
        p = np.array([d * math.cos(a), d * math.sin(a)])
        layer.reset(p)
        out = layer.filter(rng.normal(0, 0.1, 2), p)
        projected += out.flags["projected"]
        end = p + out.command * layer.horizon_s
        for s in np.linspace(0, 1, 11):  # independent check: sample the path
            q = p + s * (end - p)
            assert ws.sector.contains(math.hypot(*q), math.atan2(q[1], q[0]), tol=1e-7)
        assert np.linalg.norm(out.command) <= lim.max_speed_m_per_s + 1e-12
    assert projected > 100  # the boundary was exercised


def test_when_robot_is_outside_the_workspace_expect_it_sent_back_in_no_faster_than_the_limit():
    layer = cable_layer()
    p = np.array([0.15, 0.0])  # the §3.4.2 baseline pose, inside the inner arc
    layer.reset(p)
    out = layer.filter(np.array([-0.05, 0.0]), p)  # pushing further in
    assert out.flags["projected"] and out.command[0] > 0 and np.linalg.norm(out.command) <= 0.05 + 1e-12


def test_when_position_targets_leave_the_joint_box_or_jump_expect_clamp_and_flags():
    lim = PageLimits()
    layer = SafetyLayer.for_page(lim, step_s=0.01)
    q = np.array(lim.joint_high_rad) - 0.001
    layer.reset(q)
    out = layer.filter(q + 1.0, q)  # past the limit by ~1 rad
    assert out.flags["projected"]
    assert np.all(out.command <= np.array(lim.joint_high_rad) + 1e-12)
    layer.reset(np.zeros(3))
    out = layer.filter(np.array([0.5, 0.0, 0.0]), np.zeros(3))  # 50 rad/s asked for
    assert out.flags["clipped"] and out.command[0] == pytest.approx(min(3.0 * 0.01, 100.0 * 0.01 ** 2))
    assert out.flags["accel_limited"]


def test_when_the_policy_stops_feeding_the_watchdog_expect_the_robot_stopped_once():
    stops = []
    dog = Watchdog(0.1, lambda: stops.append(time.monotonic()))
    try:
        dog.feed()
        t0 = time.monotonic()
        time.sleep(0.3)
        assert len(stops) == 1, "fires once, then stays disarmed until fed"
        # it fired after the timeout and promptly (poll 20 ms; margin for a loaded machine)
        assert 0.1 <= stops[0] - t0 <= 0.25
        assert dog.take_fired() and not dog.take_fired()
        for _ in range(10):  # fed every 30 ms: never fires
            dog.feed()
            time.sleep(0.03)
        assert len(stops) == 1
    finally:
        dog.close()


@pytest.mark.parametrize("page", ["small", "large"])
def test_the_flip_demonstrations_pass_the_default_page_limits_untouched(page):
    """The DMP / demonstration policies must run on the robot unchanged: the §2.4.3 families, played at 100 Hz
    as TrajectoryPolicy plays them, raise no safety flag (measured: <= 1.5 rad/s, <= 25 rad/s^2)."""
    from tactrl.envs import PageWorldParams
    from tactrl.primitives import FAMILIES, FlipGeometry, TrajectoryCommand, make_demonstrations

    w = PageWorldParams(page=page)
    geom = FlipGeometry(w.spine_yz_m, w.page_width_m, w.grasp_inset_m)
    layer = SafetyLayer.for_page(PageLimits(), step_s=0.01)
    for fam in FAMILIES:
        for demo in make_demonstrations(fam, 5, geom, w.arm, seed=1):
            cmd = TrajectoryCommand(demo.t_s, demo.joints)
            q = cmd(torch.arange(0, demo.t_s[-1], 0.01, dtype=torch.float64)[:, None]).double().numpy()
            layer.reset(q[0])
            for target in q[1:]:
                out = layer.filter(target, target)
                assert not any(out.flags.values()), (fam, out.flags)
                assert np.allclose(out.command, target)
