"""PageFlipEnv: specs, seeding, home grasp, demonstrations that flip the page and are felt, scenes, bad input."""

from __future__ import annotations

import logging
import math

import mujoco
import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from tactrl.data import flip_traces, rollout_demo, run_family
from tactrl.envs import PageFlipEnv, PageWorldParams, default_page_scene, load_model
from tactrl.envs._page_world import ASSET_DIR, asset_files
from tactrl.primitives import make_demonstrations
from tactrl.sensors import APICAL_TUFT

TUFT = [j - 1 for j in APICAL_TUFT]


@pytest.fixture(scope="module")
def small() -> PageFlipEnv:
    return PageFlipEnv(seed=0)


def test_constructible_with_no_arguments_and_passes_torchrl_spec_checks(small):
    check_env_specs(small)
    assert small.world.page == "small"
    td = small.reset()
    assert td["tactile", "pdc"].shape == (2,) and td["tactile", "pac"].shape == (2, 22)
    assert td["tactile", "electrodes"].shape == (2, 19)
    assert td["tactile", "tdc"].shape == (2,) and td["tactile", "tac"].shape == (2,)
    assert td["joints", "pos"].shape == (3,) and td["state", "binder_markers"].shape == (3,)
    assert td["state", "page_angle"].shape == (1,) and td["time", "sim"].dtype == torch.float64


def test_large_page_passes_spec_checks():
    env = PageFlipEnv(page="large", seed=0)
    check_env_specs(env)
    assert env.world.page_width_m == pytest.approx(0.2794)


def test_episode_starts_at_home_with_the_page_gripped(small):
    td = small.reset()
    np.testing.assert_allclose(td["joints", "pos"].numpy(), small.home_joints, atol=2e-3)
    assert abs(td["state", "page_angle"].item()) < math.radians(3)
    base = small.biotac_params.pdc_baseline
    gain = small.biotac_params.pdc_counts_per_n
    # each finger presses ~ kp * pinch depth = 1.5 N: P_dc sits ~gain * 1 N or more above its baseline
    assert torch.all(td["tactile", "pdc"] > base + gain * 1.0)
    shift = td["tactile", "electrodes"][:, TUFT].numpy() - small.sensor.electrode_baseline[:, TUFT]
    assert np.all(shift > 50)  # the apical tuft meets the page (fig. 2.4b)
    assert td["state", "binder_markers"].abs().max() < 1e-6


def test_biotac_reads_baseline_once_the_fingers_let_go(small):
    small.reset()
    d = small.mj_data
    d.ctrl[small._act_finger] = -0.004  # open both fingers
    mujoco.mj_step(small.mj_model, d, nstep=400)
    forces = np.zeros((2, small.world.substeps))
    for _ in range(30):
        r = small.sensor.step(small._contacts(), forces)
    p = small.biotac_params
    assert np.all(np.abs(r.pdc - p.pdc_baseline) < 6 * p.pdc_noise_counts + 3)
    assert np.all(np.abs(r.electrodes - small.sensor.electrode_baseline) < 6 * p.electrode_noise_counts + 1)


def test_pinch_pressure_rises_monotonically_with_pinch_depth():
    pdc, tuft = [], []
    for depth in (0.002, 0.004, 0.006):
        env = PageFlipEnv(world=PageWorldParams(pinch_depth_m=depth), biotac={"pdc_noise_counts": 0.0,
                          "electrode_noise_counts": 0.0, "pdc_drift_counts_per_sqrt_s": 0.0}, seed=0)
        td = env.reset()
        pdc.append(td["tactile", "pdc"].numpy())
        tuft.append(td["tactile", "electrodes"][:, TUFT].numpy().mean(1))
    assert np.all(np.diff(np.array(pdc), axis=0) > 0) and np.all(np.diff(np.array(tuft), axis=0) > 0)


def test_same_seed_same_rollout_other_seed_other_noise():
    def run(seed):
        env = PageFlipEnv(seed=seed)
        demo = make_demonstrations("semi_circular", 1, env.geometry, env.arm, seed=0)[0]
        return rollout_demo(env, demo, max_steps=40)

    a, b, c = run(3), run(3), run(4)
    assert torch.equal(a["next", "tactile", "pac"], b["next", "tactile", "pac"])
    assert torch.equal(a["next", "joints", "pos"], b["next", "joints", "pos"])
    assert not torch.equal(a["next", "tactile", "pdc"], c["next", "tactile", "pdc"])


@pytest.mark.parametrize("page", ["small", "large"])
def test_semi_circular_demonstration_flips_the_page(page):
    env = PageFlipEnv(page=page, seed=0)
    demo = make_demonstrations("semi_circular", 1, env.geometry, env.arm, seed=0)[0]
    tr = flip_traces(rollout_demo(env, demo))
    assert abs(tr["page_angle_deg"][0]) < 3.0
    assert tr["page_angle_deg"][-1] >= 150.0  # issue 3: from ~0 to >= 150 deg
    # the page stayed in the pinch: both fingers pressing throughout
    assert np.all(tr["pdc"] > env.biotac_params.pdc_baseline + 0.5 * env.biotac_params.pdc_counts_per_n)


def _family_means(page: str, n: int, seed: int) -> dict[str, dict[str, float]]:
    env = PageFlipEnv(page=page, seed=seed)
    out = {}
    for i, fam in enumerate(("semi_circular", "warping", "aggressive")):
        rows, _ = run_family(env, fam, n, seed=seed * 31 + i)
        out[fam] = {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}
    return out


def _check_families_are_felt(means: dict[str, dict[str, float]]) -> None:
    semi, warp, aggr = means["semi_circular"], means["warping"], means["aggressive"]
    # Margins. Measured with recipes/flip_demos.py on the 20-sheet stack (seed 0, 15 rollouts per family, mean +- std,
    # small / large page): semi-circular largest P_dc jump 8.3 +- 2.4 / 8.6 +- 1.6 counts, warping late in the
    # move 47.9 +- 15.5 / 41.3 +- 20.8; tuft electrodes semi 39.5 +- 8.3 / 31.8 +- 6.3, warping late 273 +- 96 /
    # 275 +- 54. Taking warping's mean minus and the semi-circle's mean plus two standard errors of a 10-rollout
    # mean leaves 3.9x / 2.9x (P_dc) and 4.7x / 6.7x (electrodes): 2x and 3x sit below both.
    assert warp["max_dpdc_late"] > 2.0 * semi["max_dpdc"]
    assert warp["max_delectrode_late"] > 3.0 * semi["max_delectrode"]
    # D_markers (path length summed over the 3 markers): the yank drags the binder 268 +- 20 / 263 +- 23 mm against
    # 17.5 +- 7.1 / 18.4 +- 5.0 mm for a semi-circle (11.6x at two standard errors); 5x and 150 mm (the smallest of
    # 30 aggressive rollouts: 225 mm) are inside that.
    assert aggr["binder_displacement_mm"] > 5.0 * semi["binder_displacement_mm"]
    assert aggr["binder_displacement_mm"] > 150.0


def test_families_are_felt_small_page_three_rollouts():
    _check_families_are_felt(_family_means("small", 3, seed=0))


@pytest.mark.slow
@pytest.mark.parametrize("page", ["small", "large"])
def test_families_are_felt_over_ten_rollouts(page):
    _check_families_are_felt(_family_means(page, 10, seed=1))


@pytest.mark.parametrize("page", ["small", "large"])
def test_the_gripped_stack_has_the_mass_and_stiffness_of_its_sheets(page):
    """§2.5.2's stack of 20 sheets by default: m = n rho_A W L, k = n (E t^3 / 12) L / w (loose sheets side by side),
    against the numbers by hand and against what MuJoCo compiled."""
    W = {"small": 8.5 * 0.0254, "large": 11 * 0.0254}[page]
    L = 11 * 0.0254
    one = PageWorldParams(page=page, sheets=1)
    stack = PageWorldParams(page=page)
    assert stack.sheets == 20
    assert one.stack_mass_kg == pytest.approx(80e-3 * W * L, rel=1e-12)  # 80 g/m^2 sheet: 4.8 g / 6.2 g
    assert stack.stack_mass_kg == pytest.approx(20 * 80e-3 * W * L, rel=1e-12)
    assert stack.stack_thickness_m == pytest.approx(20 * 1e-4)
    k_one = 4e9 * (1e-4) ** 3 / 12 * L / (W / 10)
    assert one.hinge_stiffness_nm_per_rad == pytest.approx(k_one, rel=1e-12)
    assert stack.hinge_stiffness_nm_per_rad == pytest.approx(20 * k_one, rel=1e-12)
    assert stack.hinge_damping_nms_per_rad == pytest.approx(20 * 2e-5)
    m = PageFlipEnv(world=stack, seed=0).mj_model
    strips = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"strip_{i}") for i in range(stack.n_strips)]
    assert float(m.body_mass[strips].sum()) == pytest.approx(stack.stack_mass_kg, rel=1e-5)
    hinge = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "page_1")
    assert float(m.jnt_stiffness[hinge]) == pytest.approx(stack.hinge_stiffness_nm_per_rad, rel=1e-5)


def test_packaged_assets_match_the_generator():
    for name, text in asset_files().items():
        assert (ASSET_DIR / name).read_text() == text, f"{name} is stale: python -m tactrl.envs._page_world"


@pytest.mark.parametrize("page", ["small", "large"])
def test_every_scene_steps_one_second_under_random_targets_without_warnings(page):
    scene = default_page_scene(page)
    model = load_model(scene)  # the packaged file, as a user would load it
    assert model.opt.timestep == pytest.approx(PageWorldParams().timestep_s)
    env = PageFlipEnv(world=PageWorldParams(page=page, model_path=str(scene)), seed=0)
    env.reset()
    rng = np.random.default_rng(0)
    lim = env.joint_limits
    target = env.home_joints.copy()
    for k in range(100):  # 1 s: a new random target every 0.1 s, anywhere in the joint limits
        if k % 10 == 0:
            target = rng.uniform(lim[:, 0], lim[:, 1])
        td = env.step(TensorDict({"action": torch.as_tensor(target, dtype=torch.float32)}, []))["next"]
        assert not td["safety", "unstable"].item()
    warnings = {mujoco.mjtWarning(i).name: env.mj_data.warning[i].number for i in range(len(env.mj_data.warning))}
    assert not any(warnings.values()), warnings


def _step(env, action):
    return env.step(TensorDict({"action": torch.as_tensor(action, dtype=torch.float32)}, []))


def test_when_action_is_not_finite_expect_value_error_before_stepping(small):
    small.reset()
    t = small.mj_data.time
    with pytest.raises(ValueError, match="'action'.*finite"):
        _step(small, [float("nan"), 0.0, 0.0])
    assert small.mj_data.time == t


def test_when_action_has_the_wrong_shape_expect_value_error_naming_the_key(small):
    small.reset()
    with pytest.raises(ValueError, match="'action'.*shape"):
        _step(small, [0.0, 0.0])


def test_when_target_is_past_a_joint_limit_expect_value_error_before_stepping(small):
    small.reset()
    t = small.mj_data.time
    bad = small.home_joints.copy()
    bad[2] = math.radians(130.0)  # J6 is limited to +-115 deg
    with pytest.raises(ValueError, match="'action'.*J6"):
        _step(small, bad)
    assert small.mj_data.time == t


def test_when_targets_jump_expect_rate_clipping_flagged(small):
    small.reset()
    target = small.home_joints + np.array([0.3, 0.0, 0.0])
    td = _step(small, target)["next"]
    assert td["safety", "clipped"].item()
    step = td["safety", "applied_action"].numpy() - small.home_joints
    assert step[0] == pytest.approx(small.max_joint_speed * small.world.step_s, rel=1e-4)


def test_when_physics_blows_up_expect_truncation_with_a_flag(small, caplog):
    first = small.reset()
    small.mj_data.qvel[0] = float("inf")
    with caplog.at_level(logging.WARNING):
        td = _step(small, small.home_joints)["next"]
    assert td["safety", "unstable"].item() and td["truncated"].item() and td["done"].item()
    assert "instability" in caplog.text
    # the last valid reading, never garbage; the clock goes on (MuJoCo's auto-reset is off)
    for key in ("pdc", "pac", "electrodes", "tdc", "tac"):
        assert torch.isfinite(td["tactile", key]).all()
    assert td["time", "sim"].item() == pytest.approx(first["time", "sim"].item() + small.world.step_s)


def test_when_the_binder_falls_off_the_support_expect_truncation_with_the_unstable_flag(small, caplog):
    small.reset()
    qadr = small._binder_qadr  # the binder's free joint: x, y, z, quaternion
    small.mj_data.qpos[qadr + 1] = 0.5  # past the support's edge (half-width 0.36 m)
    small.mj_data.qpos[qadr + 2] = small.world.support_height_m - 0.05
    with caplog.at_level(logging.WARNING):
        td = _step(small, small.home_joints)["next"]
    assert td["safety", "unstable"].item() and td["truncated"].item() and td["done"].item()
    assert "binder fell off the support" in caplog.text


@pytest.mark.parametrize("field,value", [("binder_mass_kg", -1.0), ("n_strips", 1), ("timestep_s", 0.0),
                                         ("page", "medium"), ("grasp_inset_m", 0.05), ("sheets", 0),
                                         ("sheet_hinge_damping_nms_per_rad", -1e-5)])
def test_when_world_parameter_is_invalid_expect_error_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        PageFlipEnv(world={field: value})


def test_when_world_has_an_unknown_field_expect_error_naming_it():
    with pytest.raises(ValueError, match="page_colour"):
        PageFlipEnv(world={"page_colour": "blue"})


def test_when_a_custom_model_uses_pyramidal_cones_expect_error_naming_the_option(tmp_path):
    from tactrl.envs._page_world import PageWorldParams, page_flip_mjcf, page_flip_scene

    (tmp_path / "page_flip.xml").write_text(page_flip_mjcf(PageWorldParams()).replace('cone="elliptic"', 'cone="pyramidal"'))
    (tmp_path / "scene.xml").write_text(page_flip_scene("page_flip.xml"))
    with pytest.raises(ValueError, match="elliptic"):
        PageFlipEnv(world={"model_path": str(tmp_path / "scene.xml")})


def test_fingertip_contacts_equal_an_explicit_projection_on_the_sensor_axes():
    """The BioTac frame transform (one matrix product per contact) against the geometry written out: project the
    contact point (from the pad face centre) and the force on the fingertip onto u = finger y, w = c * finger z
    (c: the closing sign, so w points out of the pad), v = w x u; mj_contactForce gives the force in the contact
    frame, applied +f to geom2 and -f to geom1."""
    env = PageFlipEnv(seed=0)
    env.reset()
    m, d = env.mj_model, env.mj_data
    pad_half = 0.0015
    demo = make_demonstrations("aggressive", 1, env.geometry, env.arm, seed=0)[0]
    checked = 0
    for q in demo.joints[1:60]:  # the yank: contacts shift, tilt and slip on both pads
        env._advance(q)
        got = env._contacts()
        rows = []
        for i in range(d.ncon):
            con = d.contact[i]
            f1, f2 = env._geom_finger[con.geom[0]], env._geom_finger[con.geom[1]]
            if max(f1, f2) < 0 or con.efc_address < 0:
                continue
            finger, sign = (f2, 1.0) if f2 >= 0 else (f1, -1.0)
            f6 = np.zeros(6)
            mujoco.mj_contactForce(m, d, i, f6)
            force = sign * con.frame.reshape(3, 3).T @ f6[:3]
            body = env._finger_body[finger]
            rot = d.xmat[body].reshape(3, 3)
            u, w = rot[:, 1], rot[:, 2] * env._closing_sign[finger]
            v = np.cross(w, u)
            rel = con.pos - (d.xpos[body] + pad_half * w)
            rows.append((finger, 1e3 * np.array([rel @ u, rel @ v, rel @ w]), f6[0], np.array([force @ u, force @ v])))
        assert len(rows) == got.sensor.size
        for k, (finger, pos, fn, tang) in enumerate(rows):
            assert got.sensor[k] == finger
            np.testing.assert_allclose(got.position_mm[k], pos, atol=1e-9)
            np.testing.assert_allclose([got.normal_n[k], *got.tangential_n[k]], [max(fn, 0.0), *tang], atol=1e-9)
            checked += 1
    assert checked > 100


def test_a_model_path_scene_records_with_every_file_it_includes():
    scene = default_page_scene("small")
    env = PageFlipEnv(world=PageWorldParams(page="small", model_path=str(scene)), seed=0)
    got = {name: data for name, data, _ in env.mjcf_attachments()}
    assert got == {"mjcf/scene.xml": scene.read_bytes(), "mjcf/page_flip.xml": (scene.parent / "page_flip.xml").read_bytes()}
