"""CableEnv: calibrated tension, touch carries the state, workspace safety, seeding, specs, bad input."""

from __future__ import annotations

import logging
import math

import mujoco
import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs import SerialEnv
from torchrl.envs.utils import check_env_specs

from tactrl.envs import CableEnv, CableWorldParams
from tactrl._mjcf import mjcf_attachments
from tactrl.policies import RandomSectorPolicy


# the arm executes commands exactly: for tests of the workspace geometry itself
EXACT_MOTION = {"motion_gain_std_frac": 0.0, "motion_heading_std_deg": 0.0, "motion_drift_std_frac": 0.0,
                "motion_tracking_std_frac": 0.0, "motion_shake_frequency_hz": 0.0}


def short_env(steps: int = 60, seed: int = 0, **world) -> CableEnv:
    return CableEnv(world=CableWorldParams(episode_steps=steps, **world), seed=seed)


def analytic_cable_length(env: CableEnv) -> float:
    """Tether -> tangent -> arc over the rod -> tangent -> rig site, from the model's geometry."""
    m, d = env.mj_model, env.mj_data
    r = float(m.geom("rod").size[0])
    tether = d.site("tether").xpos[:2]
    rig = d.site("rig_cable").xpos[:2]
    rho_t, th_t = np.hypot(*tether), math.atan2(tether[1], tether[0])
    rho_g, th_g = np.hypot(*rig), math.atan2(rig[1], rig[0])
    beta_t, beta_g = math.acos(r / rho_t), math.acos(r / rho_g)
    # the cable rises on the rod's left (tangent at th_t - beta_t) and leaves from its top (th_g + beta_g)
    wrap = (th_t - beta_t - (th_g + beta_g)) % (2 * math.pi)
    return math.sqrt(rho_t**2 - r**2) + math.sqrt(rho_g**2 - r**2) + r * wrap


def test_specs_check():
    check_env_specs(short_env(20))


def test_tension_equals_k_stretch_over_sweep():
    env = short_env()
    env.reset()
    k, l0 = env.world.cable_stiffness_n_per_m, env.world.cable_rest_length_m
    taut = 0
    for d in (0.14, 0.17, 0.20, 0.24, 0.28, 0.32):
        for alpha in np.radians([-60, -30, 0, 30, 60]):
            env.place_grasp(d, alpha, seconds=3.0)
            length = analytic_cable_length(env)
            # the wrap geometry is MuJoCo's too, to numerical precision
            assert length == pytest.approx(env.mj_data.ten_length[0], abs=1e-6)
            expected = k * max(length - l0, 0.0)
            carried = float(np.linalg.norm(env.gel_force_n()))  # what the gel holds at rest
            reported = env.cable_state()[2]
            if expected == 0.0:
                # slack: only the creeping gel's damping force remains (~2e-5 N 1.5 s after unloading,
                # decaying with the 0.45 s creep time); 1e-4 N is 0.02 % of the workspace's smallest tension
                assert carried < 1e-4 and reported == 0.0
            else:
                taut += 1
                assert carried == pytest.approx(expected, rel=0.05)
                assert reported == pytest.approx(expected, rel=0.05)
    assert taut >= 15  # the sweep covers both regimes


def test_tension_direction_follows_alpha():
    env = short_env()
    env.reset()
    for alpha_deg in (-55, -20, 0, 25, 55):
        env.place_grasp(0.27, math.radians(alpha_deg), seconds=3.0)
        fx, fy = env.gel_force_n()
        # the gel pulls the rig away from the anchor, i.e. along +alpha; the cable pulls towards it
        assert math.degrees(math.atan2(fy, fx)) == pytest.approx(alpha_deg, abs=2.0)
        centre = np.linalg.norm(env.sensor.markers_mm, axis=-1) < 2.0
        ux, uy = env.tactile_frame()[centre].mean(axis=0)
        # markers at the patch move with the rig: towards the anchor, alpha + 180 deg
        diff = (math.degrees(math.atan2(uy, ux)) - (alpha_deg + 180) + 180) % 360 - 180
        assert abs(diff) < 5.0


def _rollouts(seed: int, n: int, steps: int) -> TensorDict:
    env = short_env(steps, seed=seed)
    policy = RandomSectorPolicy(seed=seed)
    return torch.stack([env.rollout(steps, policy, break_when_any_done=False) for _ in range(n)])


def test_same_seed_same_rollout_other_seed_different():
    a = _rollouts(seed=5, n=2, steps=30)
    b = _rollouts(seed=5, n=2, steps=30)
    c = _rollouts(seed=6, n=2, steps=30)
    assert torch.equal(a["next", "observation"], b["next", "observation"])
    assert torch.equal(a["action"], b["action"])
    assert not torch.allclose(a["next", "observation"], c["next", "observation"])


@pytest.mark.parametrize("world", [{}, {"motion_shake_frequency_hz": 5.0, "motion_shake_damping_ratio": 0.05,
                                             "motion_tracking_std_frac": 0.5}], ids=["default", "violent_arm"])
def test_when_commands_are_random_expect_workspace_never_left(world):
    env = short_env(400, seed=3, **world)
    ws = env.workspace
    vmax = env.world.max_speed_m_per_s
    gen = torch.Generator().manual_seed(0)
    td = env.reset()
    flags = []
    for _ in range(400):
        td["action"] = (torch.rand(2, generator=gen) * 2 - 1) * 0.12  # up to 2.4x the speed bound
        prev = td["state", "gripper_xy"].double()
        td = env.step(td)["next"]
        d, a = ws.to_polar(td["state", "gripper_xy"].double().numpy())
        assert ws.contains(d, a, tol=1e-6)
        # what the arm executed stays within the speed bound (float32 rounding aside)
        applied = td["safety", "applied_action"].double()
        assert torch.linalg.vector_norm(applied) <= vmax * (1 + 1e-5)
        moved = (td["state", "gripper_xy"].double() - prev) / env.world.step_s
        assert torch.allclose(moved, applied, atol=1e-4)  # applied_action is the motion that happened
        # the rig (the paper's Aruco marker) stays within the gel's deflection of the workspace
        assert ws.d_min - 2e-3 <= td["state", "cable_length"].item() <= ws.d_max + 2e-3
        flags.append((td["safety", "projected"].item(), td["safety", "clipped"].item()))
    assert any(p for p, _ in flags) and any(c for _, c in flags)


def test_when_pushed_outwards_at_the_rim_expect_projection_flag_and_tangential_motion():
    env = short_env(50, seed=0, start_length_m=0.32, start_angle_deg=0.0, **EXACT_MOTION)
    td = env.reset()
    td["action"] = torch.tensor([0.03, 0.01])
    nxt = env.step(td)["next"]
    assert nxt["safety", "projected"].item()
    applied = nxt["safety", "applied_action"].numpy()
    assert applied[0] < 1e-3 and applied[1] == pytest.approx(0.01, rel=0.05)


def test_when_action_is_not_finite_expect_value_error_before_physics():
    env = short_env()
    td = env.reset()
    t0 = env.mj_data.time
    td["action"] = torch.tensor([float("nan"), 0.0])
    with pytest.raises(ValueError, match="'action'.*finite"):
        env.step(td)
    assert env.mj_data.time == t0


def test_when_action_has_wrong_shape_expect_value_error_naming_key_and_shape():
    env = short_env()
    td = env.reset()
    td["action"] = torch.zeros(3)
    with pytest.raises(ValueError, match=r"'action' must have shape \[2\], got \[3\]"):
        env.step(td)


@pytest.mark.parametrize(
    "section,field,value",
    [("world", "cable_stiffness_n_per_m", 0.0), ("world", "cable_rest_length_m", 0.0),
     ("world", "cable_rest_length_m", -0.1), ("gelsight", "shear_stiffness_n_per_m", -5.0),
     ("gelsight", "rows", 0), ("world", "d_max_m", 0.1), ("world", "motion_gain_std_frac", -0.1),
     ("world", "motion_tracking_time_s", 0.0), ("world", "motion_shake_damping_ratio", 1.0),
     ("world", "motion_shake_frequency_hz", 40.0), ("world", "rig_pull_height_mm", float("nan")),
     ("gelsight", "relaxation_time_s", 0.0), ("gelsight", "relaxation_ratio", -1.0),
     ("gelsight", "elongation_per_shift", float("inf"))],
)
def test_when_parameter_invalid_expect_error_naming_field(section, field, value):
    with pytest.raises(ValueError, match=field):
        CableEnv(**{section: {field: value}})


def test_when_config_has_unknown_field_expect_error_naming_it():
    with pytest.raises(ValueError, match="stifness"):
        CableEnv(world={"stifness": 3.0})


def test_when_physics_blows_up_expect_truncation_flag_and_logged_reason(caplog):
    env = short_env()
    td = env.reset()
    last = td["tactile", "markers"].clone()
    gid = env.mj_model.joint("gel_x").id
    env.mj_model.jnt_stiffness[gid] = 1e13  # far beyond what the 2 ms step can integrate
    td["action"] = torch.tensor([0.03, 0.0])
    with caplog.at_level(logging.WARNING, logger="tactrl.envs._cable"):
        nxt = env.step(td)["next"]
    assert nxt["safety", "unstable"].item() and nxt["truncated"].item() and nxt["done"].item()
    assert "instability" in caplog.text
    assert torch.isfinite(nxt["observation"]).all()  # the last valid frame, not garbage
    assert torch.equal(nxt["tactile", "markers"], last)
    # the clock goes on (MuJoCo's auto-reset, which would set it back to 0, is off)
    assert nxt["time", "sim"].item() == pytest.approx(td["time", "sim"].item() + env.world.step_s)


def test_when_friction_is_low_expect_slip_and_relaxed_field():
    env = CableEnv(world=CableWorldParams(episode_steps=100), gelsight={"friction_coefficient": 0.1}, seed=0)
    td = env.reset()
    slipped = False
    for _ in range(25):
        td["action"] = torch.tensor([0.03, 0.0])
        td = env.step(td)["next"]
        slipped |= td["safety", "slipped"].item()
        # the friction limit mu N grows with the pull (the rig wedges, N = N0 + kappa_w |F|): ~1.7 N here
        cap = 0.1 * env.normal_force_n()
        assert cap >= 0.1 * env.gel_params.grip_force_n
        assert np.linalg.norm(env.gel_force_n()) <= cap * 1.01
    assert slipped
    assert td["state", "cable_tension"].item() > cap  # the cable pulls harder than the gel can hold


def test_serial_env_batches_cable_envs():
    env = SerialEnv(2, lambda: short_env(10))
    env.set_seed(0)
    td = env.rollout(5, RandomSectorPolicy(seed=0))
    assert td.shape == (2, 5) and td["next", "observation"].shape == (2, 5, 260)
    assert not torch.equal(td[0]["next", "observation"], td[1]["next", "observation"])


@pytest.mark.slow
def test_parallel_env_batches_cable_envs():
    from torchrl.envs import ParallelEnv

    env = ParallelEnv(2, lambda: short_env(10))
    try:
        env.set_seed(0)
        td = env.rollout(5, RandomSectorPolicy(seed=0))
        assert td.shape == (2, 5)
    finally:
        env.close()


def test_render_offscreen_or_explain():
    env = short_env()
    env.reset()
    try:
        frame = env.render()
    except RuntimeError as err:
        assert "MUJOCO_GL" in str(err)
        pytest.skip(f"no OpenGL backend here: {err}")
    assert frame.shape == (env.world.render_height, env.world.render_width, 3) and frame.dtype == np.uint8
    assert frame.std() > 5  # not a blank image


def test_from_pixels_adds_frames_to_every_step():
    env = CableEnv(world=CableWorldParams(episode_steps=5, render_width=64, render_height=48), from_pixels=True, seed=0)
    try:
        env.render()
    except RuntimeError as err:
        pytest.skip(f"no OpenGL backend here: {err}")
    check_env_specs(env)
    td = env.rollout(3, RandomSectorPolicy(seed=0))
    assert td["next", "pixels"].shape == (3, 48, 64, 3) and td["next", "pixels"].dtype == torch.uint8


def test_reset_seed_replays_one_episode_and_first_episode_skips_ahead():
    policy = RandomSectorPolicy(seed=1)
    env = short_env(20, seed=4)
    eps = [env.rollout(20, policy, break_when_any_done=False) for _ in range(3)]
    seeds = [int(e["meta", "episode_seed"][0]) for e in eps]
    assert len(set(seeds)) == 3 and all(torch.all(e["meta", "episode_seed"] == s) for e, s in zip(eps, seeds))
    # episode 2 alone, from its seed, on a fresh env: bit-identical
    other = short_env(20, seed=123)
    td = other.reset(TensorDict({"meta": {"reset_seed": torch.tensor([seeds[2]])}}, batch_size=[]))
    replay = other.rollout(20, RandomSectorPolicy(seed=1), auto_reset=False, tensordict=td, break_when_any_done=False)
    assert torch.equal(replay["next", "observation"], eps[2]["next", "observation"])
    # a resumed env (first_episode=2) starts where the first left off
    resumed = CableEnv(world=CableWorldParams(episode_steps=20), seed=4, first_episode=2)
    again = resumed.rollout(20, RandomSectorPolicy(seed=1), break_when_any_done=False)
    assert torch.equal(again["next", "observation"], eps[2]["next", "observation"])


def test_mjcf_attachments_carry_every_file_mujoco_loads_for_the_scene(tmp_path, caplog):
    scene = tmp_path / "m" / "scene.xml"
    (scene.parent / "parts").mkdir(parents=True)
    body = '<mujoco><worldbody><body name="{}"><geom size="0.1"/></body></worldbody>{}</mujoco>'.format
    scene.write_text(body("base", '<include file="parts/arm.xml"/>'))
    # as in MuJoCo, a nested include's path is relative to the main file's folder, not to the including file
    (scene.parent / "parts" / "arm.xml").write_text(body("arm", '<include file="parts/hand.xml"/>'))
    (scene.parent / "parts" / "hand.xml").write_text('  <?xml version="1.0"?>\n' + body("hand", ""))
    model = mujoco.MjModel.from_xml_path(str(scene))  # the reference: what MuJoCo itself loads
    assert {model.body(i).name for i in range(model.nbody)} == {"world", "base", "arm", "hand"}
    with caplog.at_level(logging.WARNING):
        got = {name: data for name, data, media in mjcf_attachments(scene) if media == "application/xml"}
    assert got == {f"mjcf/{f.relative_to(scene.parent).as_posix()}": f.read_bytes()
                   for f in (scene, scene.parent / "parts" / "arm.xml", scene.parent / "parts" / "hand.xml")}
    assert "hand.xml: attached without following its includes" in caplog.text  # a declaration after blanks
    with pytest.raises(FileNotFoundError, match="absent.xml"):
        mjcf_attachments(tmp_path / "absent.xml")
    names = [name for name, _, _ in CableEnv(seed=0).mjcf_attachments()]
    assert names == ["mjcf/scene.xml", "mjcf/cable.xml"]  # the packaged scene includes the cable model


def test_mjcf_attachments_name_files_outside_the_folder_apart_and_follow_the_given_path(tmp_path, caplog):
    (tmp_path / "scene").mkdir()
    (tmp_path / "common").mkdir()
    scene = tmp_path / "scene" / "scene.xml"
    scene.write_text('<mujoco><include file="arm.xml"/><include file="../common/arm.xml"/></mujoco>')
    (tmp_path / "scene" / "arm.xml").write_text('<mujoco><worldbody><body name="a1"/></worldbody></mujoco>')
    (tmp_path / "common" / "arm.xml").write_text(
        '<?xml version="1.0" encoding="x-made-up"?><mujoco><worldbody><body name="c1"/></worldbody></mujoco>')
    (tmp_path / "b").mkdir()  # the scene file linked from another folder: MuJoCo reads includes from there
    (tmp_path / "b" / "scene.xml").symlink_to(scene)
    (tmp_path / "b" / "arm.xml").write_text('<mujoco><worldbody><body name="b1"/></worldbody></mujoco>')
    with caplog.at_level(logging.WARNING):
        for path, arm in ((scene, "a1"), (tmp_path / "b" / "scene.xml", "b1")):
            model = mujoco.MjModel.from_xml_path(str(path))  # the reference: the bodies MuJoCo loads from this path
            assert [model.body(i).name for i in range(model.nbody)] == ["world", arm, "c1"]
            got = {name: data for name, data, _ in mjcf_attachments(path)}
            assert list(got) == ["mjcf/scene.xml", "mjcf/arm.xml", "mjcf/../common/arm.xml"], path
            assert arm.encode() in got["mjcf/arm.xml"], path
    assert "not readable here" in caplog.text  # the unknown encoding MuJoCo's parser ignores
