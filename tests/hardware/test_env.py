"""HardwareEnv on in-process fake drivers: the sim's keys and specs, fixed rate, faults -> flags or deactivation."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from tactrl.envs import CableEnv, CableWorldParams, PageFlipEnv, PageWorldParams
from tactrl.hardware import (
    EStopError, HardwareDeactivatedError, HardwareEnv, HardwareError, HardwareReadError, NonFiniteCommandError,
)

from .conftest import FakeBioTac, FakeGelSight, FakeRobot


def leaf_specs(spec) -> dict:
    return {k: (tuple(v.shape), v.dtype) for k, v in spec.items(True, True)}


def test_cable_specs_are_the_sims_plus_wall_time_and_hardware_flags(fake_cable_env):
    sim = CableEnv(world=CableWorldParams(episode_steps=5))
    hw = fake_cable_env(FakeRobot(extra={"cable_length": [0.2], "cable_angle": [0.0], "cable_tension": [1.0]}))
    s, h = leaf_specs(sim.observation_spec), leaf_specs(hw.observation_spec)
    assert set(s) <= set(h) and all(h[k] == s[k] for k in s)
    assert set(h) - set(s) == {("time", "wall"), ("time", "jitter"), ("safety", "accel_limited"), ("safety", "stale")}
    assert hw.action_spec == sim.action_spec and hw.reward_spec == sim.reward_spec
    assert hw.full_done_spec == sim.full_done_spec
    check_env_specs(hw)
    sim.close()


def test_page_specs_are_the_sims_plus_wall_time_and_hardware_flags():
    sim = PageFlipEnv(world=PageWorldParams(episode_steps=3))
    robot = FakeRobot("position", 3, start=sim.home_joints, extra={"page_angle": [0.0]})
    hw = HardwareEnv("page", robot, [FakeBioTac()], world=dict(settle_s=0.0, move_s=0.01, episode_steps=3), seed=0)
    try:
        s, h = leaf_specs(sim.observation_spec), leaf_specs(hw.observation_spec)
        # privileged keys: only those the driver provides (here: page_angle, no motion-capture markers)
        assert ("state", "page_angle") in h and ("state", "binder_markers") not in h
        s = {k: v for k, v in s.items() if k[0] != "state"}
        assert all(h[k] == s[k] for k in s)
        assert hw.action_spec == sim.action_spec
        check_env_specs(hw)
    finally:
        hw.close()
        sim.close()


def test_page_motion_capture_markers_have_the_sims_shapes_order_and_values():
    from tactrl.sensors import binder_displacement_mm

    sim = PageFlipEnv(world=PageWorldParams(episode_steps=3))
    yz = np.array([[0.001, -0.002], [0.0, 0.003], [0.004, 0.0]])
    # declared out of the sim's order; the fake sends them flattened, as the socket driver does
    extra = {"pinch_pos": [0.1, 0.2, 0.3], "binder_marker_yz": yz, "binder_markers": np.linalg.norm(yz, axis=1)}
    robot = FakeRobot("position", 3, start=sim.home_joints, extra=extra)
    hw = HardwareEnv("page", robot, [FakeBioTac()], world=dict(settle_s=0.0, move_s=0.01, episode_steps=3), seed=0)
    try:
        assert list(hw.observation_spec["state"].keys()) == ["binder_markers", "binder_marker_yz", "pinch_pos"]
        s, h = leaf_specs(sim.observation_spec), leaf_specs(hw.observation_spec)
        assert all(h[("state", k)] == s[("state", k)] for k in extra)
        check_env_specs(hw)
        td = hw.rollout(3)
        assert td["next", "state", "binder_marker_yz"].shape == (3, 3, 2)
        assert torch.equal(td["next", "state", "binder_marker_yz"][-1], torch.as_tensor(yz, dtype=torch.float32))
        assert binder_displacement_mm(td) == 0.0  # markers at rest: no distance travelled
    finally:
        hw.close()
        sim.close()


def test_when_a_driver_declares_a_known_state_key_in_another_shape_expect_error_naming_it():
    robot = FakeRobot("position", 3, start=np.zeros(3), extra={"binder_marker_yz": np.zeros(6)})
    with pytest.raises(ValueError, match=r"'binder_marker_yz' must have shape \[3, 2\]"):
        HardwareEnv("page", robot, [FakeBioTac()], world=dict(settle_s=0.0, move_s=0.01))
    assert not robot.connected  # the drivers are closed again


def test_when_a_reading_lacks_a_declared_state_key_expect_retries_then_deactivation(fake_cable_env):
    robot = FakeRobot(extra={"cable_tension": [1.0]})
    env = fake_cable_env(robot)
    robot._extra = {}  # the force sensor went quiet
    stops = robot.stops
    with pytest.raises(HardwareReadError, match="cable_tension"):
        env.reset()
    assert not env.active and robot.stops == stops + 2  # reset's own stop, then the deactivation's


def test_when_no_driver_provides_ground_truth_expect_no_privileged_state_keys(fake_cable_env):
    env = fake_cable_env()
    keys = set(env.observation_spec.keys(True, True))
    assert ("state", "gripper_xy") in keys  # the arm's own position
    assert not {("state", "cable_length"), ("state", "cable_tension")} & keys
    td = env.rollout(3)
    assert ("next", "state", "cable_tension") not in td.keys(True, True)


def test_steps_at_the_configured_rate_with_the_jitter_recorded(fake_cable_env):
    env = fake_cable_env(world={"control_hz": 20.0, "episode_steps": 10})
    td = env.reset()
    t0 = time.monotonic()
    roll = env.rollout(10, auto_reset=False, tensordict=td)
    elapsed = time.monotonic() - t0
    assert elapsed == pytest.approx(0.5, abs=0.15)  # 10 ticks of 50 ms (loaded machine: generous)
    sim_t = roll["next", "time", "sim"].squeeze(-1)
    assert torch.allclose(sim_t, torch.arange(1, 11, dtype=torch.float64) * 0.05)
    jitter = roll["next", "time", "jitter"]
    assert (jitter >= 0).all() and jitter.median() < 0.02
    wall = roll["next", "time", "wall"].squeeze(-1)
    assert torch.all(torch.diff(wall) > 0.03) and abs(wall[-1].item() - time.time()) < 5
    assert roll["next", "truncated"][-1].item()


def test_when_command_is_nan_expect_typed_error_zero_velocity_sent_and_env_usable(fake_cable_env):
    robot = FakeRobot()
    env = fake_cable_env(robot)
    td = env.reset()
    td["action"] = torch.tensor([0.03, 0.0])
    td = env.step_mdp(env.step(td))
    td["action"] = torch.tensor([math.nan, 0.0])
    with pytest.raises(NonFiniteCommandError) as err:
        env.step(td)
    assert np.array_equal(robot.sent[-1], np.zeros(2)) and err.value.context["held"] == [0.0, 0.0]
    td["action"] = torch.tensor([0.01, 0.0])
    out = env.step(td)["next"]
    assert torch.isfinite(out["observation"]).all()
    assert all(np.isfinite(c).all() for c in robot.sent)


def test_when_the_action_is_bool_expect_a_typed_error_like_the_sim_and_zero_velocity_sent(fake_cable_env):
    robot = FakeRobot()
    env = fake_cable_env(robot)
    sim = CableEnv(world=CableWorldParams(episode_steps=5))
    td = env.reset()
    td["action"] = torch.tensor([0.03, 0.0])
    td = env.step_mdp(env.step(td))
    td["action"] = torch.tensor([True, False])
    with pytest.raises(ValueError, match="floating-point tensor, got dtype torch.bool") as err:
        env.step(td)
    assert isinstance(err.value, NonFiniteCommandError)
    assert np.array_equal(robot.sent[-1], np.zeros(2)) and err.value.context["held"] == [0.0, 0.0]
    sim_td = sim.reset()
    sim_td["action"] = torch.tensor([True, False])
    with pytest.raises(ValueError, match="floating-point tensor, got dtype torch.bool"):  # the same words
        sim.step(sim_td)
    sim.close()


def test_when_command_is_out_of_limits_expect_clipped_and_flagged_in_the_tensordict(fake_cable_env):
    robot = FakeRobot()
    env = fake_cable_env(robot, world={"start_angle_deg": 0.0})
    td = env.reset()
    td["action"] = torch.tensor([0.0, 0.4])
    out = env.step(td)["next"]
    assert out["safety", "clipped"].item()
    applied = out["safety", "applied_action"]
    assert torch.linalg.norm(applied) <= 0.05 + 1e-6
    assert np.array_equal(robot.sent[-1].astype(np.float32), applied.numpy())  # what was sent is what is recorded


def test_when_a_read_fails_expect_retries_then_deactivation_with_the_robot_stopped(fake_cable_env):
    robot = FakeRobot()
    env = fake_cable_env(robot, read_retries=2)
    td = env.reset()
    td["action"] = torch.tensor([0.01, 0.0])
    robot.fail_reads = 2  # two failures: the third attempt succeeds
    td = env.step_mdp(env.step(td))
    td["action"] = torch.tensor([0.01, 0.0])
    robot.fail_reads = 3
    stops = robot.stops
    with pytest.raises(HardwareReadError, match="3 times"):
        env.step(td)
    assert robot.stops > stops and not env.active
    with pytest.raises(HardwareDeactivatedError, match="robot state"):
        env.reset()


def test_when_a_reply_has_nan_expect_it_rejected_retried_then_deactivation(fake_cable_env):
    robot = FakeRobot()
    env = fake_cable_env(robot, read_retries=1)
    td = env.reset()
    robot.nan_reads = 1  # one NaN reading: rejected, the retry is good
    td["action"] = torch.tensor([0.01, 0.0])
    out = env.step(td)["next"]
    assert torch.isfinite(out["state", "gripper_xy"]).all()
    robot.nan_reads = 5
    with pytest.raises(HardwareReadError, match="not finite"):
        env.step(td)


def test_when_tactile_reads_fail_expect_retries_then_deactivation(fake_cable_env):
    gel = FakeGelSight()
    env = fake_cable_env(tactile=gel, read_retries=1)
    td = env.reset()
    assert gel.references == 1  # the reference frame is taken at reset
    gel.fail = 2
    td["action"] = torch.zeros(2)
    with pytest.raises(HardwareReadError, match="tactile"):
        env.step(td)


def test_when_the_estop_is_engaged_expect_a_typed_error_and_deactivation(fake_cable_env):
    robot = FakeRobot()
    env = fake_cable_env(robot)
    td = env.reset()
    robot.estop_on = True
    td["action"] = torch.zeros(2)
    with pytest.raises((EStopError, HardwareReadError)):
        env.step(td)
    assert not env.active


def test_when_the_policy_is_slower_than_the_watchdog_expect_the_robot_stopped_and_stale_flagged(fake_cable_env):
    robot = FakeRobot()
    env = fake_cable_env(robot, world={"control_hz": 20.0})
    td = env.reset()
    td["action"] = torch.tensor([0.02, 0.0])
    td = env.step_mdp(env.step(td))
    stops = robot.stops
    time.sleep(0.3)  # a policy that thinks for 0.3 s: the watchdog (0.1 s) stops the robot meanwhile
    assert robot.stops == stops + 1 and np.array_equal(robot.velocity, np.zeros(2))
    td["action"] = torch.tensor([0.02, 0.0])
    out = env.step(td)["next"]
    assert out["safety", "stale"].item()
    assert out["time", "jitter"].item() > 0.2  # the late tick shows in the jitter
    # ... and the command after the stop ramps up from rest under the acceleration limit
    assert np.linalg.norm(robot.sent[-1]) <= 0.5 * 0.05 + 1e-12


def test_when_exiting_the_env_on_an_error_expect_the_robot_stopped_and_drivers_closed():
    robot, gel = FakeRobot(), FakeGelSight()
    with pytest.raises(RuntimeError, match="boom"):
        with HardwareEnv("cable", robot, [gel], world=dict(settle_s=0.0, move_s=0.01), seed=0) as env:
            env.reset()
            raise RuntimeError("boom")
    assert robot.stops >= 1 and not robot.connected and not gel.connected


def test_when_drivers_do_not_fit_the_task_expect_an_error_naming_what_is_missing():
    with pytest.raises(HardwareError, match="position-commanded robot with 3 axes"):
        HardwareEnv("page", FakeRobot(), [FakeGelSight()])
    with pytest.raises(HardwareError, match="markers"):
        HardwareEnv("cable", FakeRobot(), [])
    with pytest.raises(ValueError, match="task"):
        HardwareEnv("rope", FakeRobot(), [FakeGelSight()])
    with pytest.raises(ValueError, match="start_length_m"):
        HardwareEnv("cable", FakeRobot(), [FakeGelSight()], world={"start_length_m": 0.5})


def test_reset_seed_replays_the_episodes_start_and_seeds_match_the_sim(fake_cable_env):
    """The start angle comes from the episode seed exactly as in CableEnv."""
    robot = FakeRobot()
    env = fake_cable_env(robot)
    sim = CableEnv(world=CableWorldParams(episode_steps=5), seed=0)
    for _ in range(2):
        h, s = env.reset(), sim.reset()
        assert h["meta", "episode_seed"].item() == s["meta", "episode_seed"].item()
        alpha_h = math.atan2(*h["state", "gripper_xy"].flip(0).tolist())
        alpha_s = math.atan2(*s["state", "gripper_xy"].flip(0).tolist())
        assert alpha_h == pytest.approx(alpha_s, abs=1e-5)
    again = env.reset(TensorDict({("meta", "reset_seed"): h["meta", "episode_seed"].clone()}, batch_size=[]))
    assert torch.allclose(again["state", "gripper_xy"], h["state", "gripper_xy"])
    sim.close()


def test_when_a_drivers_reading_says_estop_expect_the_estopped_property_to_say_so():
    from tactrl.hardware import RobotDriver, RobotState

    class MinimalArm(RobotDriver):  # written as tactrl/hardware/README.md shows: it only returns readings
        dim, mode = 2, "velocity"

        def __init__(self) -> None:
            super().__init__()
            self.pressed = False

        def _connect(self) -> None:
            pass

        def _close(self) -> None:
            pass

        def read_state(self) -> RobotState:
            return RobotState(np.zeros(2), np.zeros(2), estopped=self.pressed)

        def _send(self, command):
            return command

        def stop(self) -> None:
            pass

        def move_to(self, position, duration_s):
            return self.read_state()

    arm = MinimalArm()
    assert not arm.estopped
    arm.pressed = True
    assert arm.read_state().estopped and arm.estopped  # "the e-stop state seen at the last reading"
    arm.pressed = False
    arm.read_state()
    assert not arm.estopped
    # a subclass of a driver keeps recording once (no double wrapping)
    sub = type("SubArm", (MinimalArm,), {})()
    sub.pressed = True
    sub.read_state()
    assert sub.estopped and type(sub).read_state is MinimalArm.read_state


def test_page_recipes_build_the_hardware_page_env_as_the_sim_and_play_a_flip_demonstration():
    """conf/env/hardware_page.yaml as flip_demos builds it (instantiate(cfg.env, page=, seed=)), with fake drivers:
    the arm, geometry and home of PageFlipEnv, and a demonstration played through env.rollout."""
    from pathlib import Path

    from hydra import compose, initialize_config_dir
    from hydra.utils import instantiate
    from omegaconf import open_dict

    from tactrl.config import register_configs
    from tactrl.data._flip_demos import check_ground_truth, flip_traces, rollout_demo
    from tactrl.primitives import make_demonstrations

    register_configs()
    conf = Path(__file__).resolve().parents[2] / "conf"
    with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
        cfg = compose("flip_demos", overrides=["env=hardware_page", "env.world.settle_s=0.0", "env.world.move_s=0.01"])
    sim = PageFlipEnv(page="large", seed=3)
    mocap = {"binder_markers": [0.001] * 3, "binder_marker_yz": [[0.001, 0.0]] * 3, "page_angle": [0.0]}
    with open_dict(cfg):
        cfg.env.robot = {"_target_": "tests.hardware.conftest.FakeRobot", "mode": "position", "dim": 3,
                         "start": sim.home_joints.tolist(), "extra": mocap}
        cfg.env.tactile = {"biotac": {"_target_": "tests.hardware.conftest.FakeBioTac"}}
    env = instantiate(cfg.env, page="large", seed=3, _convert_="object")
    try:
        assert env.world.page == "large"
        np.testing.assert_allclose(env.home_joints, sim.home_joints, atol=1e-12)
        np.testing.assert_array_equal(env.arm.limits, sim.arm.limits)
        np.testing.assert_allclose(env.geometry.home_pose, sim.geometry.home_pose, atol=1e-12)
        check_ground_truth(env, "large")
        demo = make_demonstrations("warping", 1, env.geometry, env.arm, seed=0)[0]
        traces = flip_traces(rollout_demo(env, demo, max_steps=5))
        assert traces["binder_yz_m"].shape == (6, 3, 2) and traces["pdc"].shape == (6, 2)
        assert env.mjcf_attachments() == [] and env.params_dict()["world"]["page"] == "large"
    finally:
        env.close()
        sim.close()


def test_when_a_page_recipe_gets_a_robot_without_ground_truth_expect_an_error_naming_the_missing_keys():
    from tactrl.data._flip_demos import check_ground_truth

    robot = FakeRobot("position", 3, start=np.zeros(3))
    env = HardwareEnv("page", robot, [FakeBioTac()], world=dict(settle_s=0.0, move_s=0.01), page="small")
    try:
        with pytest.raises(ValueError, match=r"lacks \[\('state', 'binder_markers'\).*motion capture"):
            check_ground_truth(env, "small")
    finally:
        env.close()
    with pytest.raises(ValueError, match="task 'page' only"):
        HardwareEnv("cable", FakeRobot(), [FakeGelSight()], page="small")
    with pytest.raises(ValueError, match="must be one of"):
        HardwareEnv("page", FakeRobot("position", 3, start=np.zeros(3)), [FakeBioTac()], page="medium")
