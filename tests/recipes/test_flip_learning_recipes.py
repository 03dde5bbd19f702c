"""recipes/flip_nominal.py and recipes/flip_adapt.py with tiny overrides: run folders, summary keys, plots, the
skill handed from one to the other, resume checks and bad input.

The jobs run in-process on configs composed exactly as the recipes compose them (Hydra's compose API on
``conf/``), which saves the ~6 s interpreter start of a subprocess per run; the CLI itself is exercised by the
bad-input tests at the end.
"""

from __future__ import annotations

import json

import pytest
from hydra import compose, initialize_config_dir

from tactrl.config import register_configs
from tactrl.learning import LearningError, flip_adapt_run, flip_nominal_run

from .conftest import ROOT

# 0.6 s episodes; a 0.5 s flip; a pool of 3 and two updates; 2 evaluation rollouts
TINY_WORLD = ["env.world.episode_steps=60"]
TINY_LEARNING = ["search.initial_pool=3", "search.samples_per_update=2", "learning.rollouts=5",
                 "learning.eval_rollouts=2", "learning.batch=2", "learning.progress=false"]
TINY_NOMINAL = TINY_WORLD + TINY_LEARNING + ["demo.params.duration_s=[0.5,0.5]", "demo.params.hold_s=0.1"]


def composed(name: str, overrides: list[str]):
    register_configs()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3", job_name=name):
        return compose(config_name=name, overrides=overrides)


@pytest.fixture(scope="module")
def nominal_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("flip_nominal")
    summary = flip_nominal_run(composed("flip_nominal", TINY_NOMINAL + ["seed=1", "recorder=mcap"]), out)
    return out, summary


def test_flip_nominal_writes_the_summary_the_issue_names(nominal_run):
    out, summary = nominal_run
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["learning_curve"] == summary["learning_curve"]
    assert summary["page"] == "large" and summary["dims"] == 30 and summary["rollouts"] == 5
    assert [c["rollouts"] for c in summary["learning_curve"]] == [2, 4]
    assert all(set(c) == {"rollouts", "mean", "std"} for c in summary["learning_curve"])
    for part in ("initial", "final"):
        for key in ("reward_mean", "max_dpdc", "max_delectrode", "binder_displacement_mm", "final_page_angle_deg"):
            assert isinstance(summary[part][key], float), (part, key)
        assert summary[part]["rollouts"] == 2
        # success: the page ends at least FLIPPED_DEG over, per evaluation rollout
        angle_ok = summary[part]["final_page_angle_deg"] >= summary[part]["flipped_deg"]
        assert summary[part]["success_rate"] in (0.0, 0.5, 1.0)
        if summary[part]["final_page_angle_deg_std"] == 0.0:
            assert summary[part]["success_rate"] == float(angle_ok)
    assert [c["rollouts"] for c in summary["success_curve"]] == [2, 4]
    assert all(0.0 <= c["mean"] <= 1.0 for c in summary["success_curve"])
    assert summary["realtime_factor"] > 0
    for plot in ("learning_curve", "reward_components", "electrodes_bottom", "pdc", "binder_displacement",
                 "gripper_path"):
        assert (out / "plots" / f"{plot}.png").stat().st_size > 10_000, plot
    skill = json.loads((out / "skill.json").read_text())
    assert skill["kind"] == "flip_nominal" and skill["page"] == "large"
    assert len(skill["dmp"]["weights"]) == 3 and len(skill["dmp"]["weights"][0]) == 10
    assert (out / "checkpoints" / "search.pt").is_file()
    assert list((out / "metrics").rglob("*.csv"))


def test_flip_nominal_records_every_rollout_to_mcap(nominal_run):
    from tactrl.record import iter_episodes

    out, summary = nominal_run
    episodes = list(iter_episodes(out / "recordings" / "flip_nominal_large.mcap"))
    assert len(episodes) == 5 + 2 + 2  # learning rollouts, then the first and the last policy's evaluations
    assert all(e.complete for e in episodes)
    assert episodes[0].td["tactile", "pac"].shape[1:] == (2, 22)
    assert summary["recording"].endswith("flip_nominal_large.mcap")


def test_when_resuming_with_another_search_config_expect_an_error_naming_it(nominal_run):
    out, _ = nominal_run
    cfg = composed("flip_nominal", TINY_NOMINAL + ["seed=1", "resume=true", "search.epsilon=0.2"])
    with pytest.raises(LearningError, match=r"search\.epsilon"):
        flip_nominal_run(cfg, out)


def test_flip_adapt_learns_coupling_and_goal_from_the_nominal(nominal_run, tmp_path):
    nominal, _ = nominal_run
    cfg = composed("flip_adapt", TINY_WORLD + TINY_LEARNING + [f"nominal={nominal}", "goal=learned",
                                                               "adapt.study_rollouts=1"])
    summary = flip_adapt_run(cfg, tmp_path)
    assert summary["dims"] == 28  # §2.5.4: 3 PCA channels x 3 kernels x 3 joints + goal y
    assert summary["representation"] == "pca" and len(summary["pca_explained_variance_ratio"]) == 3
    g = summary["goal_y"]
    lo, hi = g["reachable_range_m"]
    assert lo <= g["learned_y_m"] <= hi and g["initial_y_m"] == pytest.approx(g["nominal_y_m"])
    assert set(summary["study"]) == {"apical", "pca"}
    assert set(summary["study"]["pca"]) == {"Functional", "Warped_1", "Warped_2", "Warped_3", "Aggressive_1",
                                            "Aggressive_2"}
    assert set(summary["final"]["reward_per_channel"]) == {"pc1", "pc2", "pc3"}
    for plot in ("learning_curve", "traces_vs_nominal", "reward_boxes", "gripper_path", "study_apical", "study_pca"):
        assert (tmp_path / "plots" / f"{plot}.png").stat().st_size > 10_000, plot


def test_the_apical_tuft_problem_with_a_known_goal_is_36_dimensional(nominal_run):
    """§2.5.3: 4 apical-tuft channels x 3 kernels x 3 joints; the goal is the small-page demonstration's end."""
    from tactrl.envs import PageFlipEnv
    from tactrl.learning import AdaptationProblem, load_skill
    from tactrl.primitives import CouplingParams
    from tactrl.rewards import fit_representation

    skill = load_skill(nominal_run[0])
    rep = fit_representation("apical", skill.moments)
    env = PageFlipEnv(page="small", seed=skill.sensor_seed, world={"episode_steps": skill.steps})
    goal = env.home_joints + 0.1
    problem = AdaptationProblem(env, skill, rep, rep.traces(skill.pdc, skill.electrodes).mean(0), "known", goal,
                                CouplingParams(), seed=0)
    assert problem.dims == 36 and problem.initial_mean().shape == (36,)
    assert (problem.initial_mean() == 0).all()  # §2.5.3: coupling weights start at zero
    assert (problem.dmp.goal == goal).all() and (problem.dmp.start == env.home_joints).all()
    assert problem.policy(problem.initial_mean()).module.coupling.weights.shape == (3, 4, 3)
    env.close()


def test_when_the_nominal_folder_is_missing_or_foreign_expect_an_error_naming_it(tmp_path):
    with pytest.raises(LearningError, match=r"nominal=.*no such run folder"):
        flip_adapt_run(composed("flip_adapt", TINY_WORLD + [f"nominal={tmp_path / 'nope'}"]), tmp_path / "a")
    foreign = tmp_path / "collect_run"
    (foreign / ".hydra").mkdir(parents=True)
    (foreign / ".hydra" / "config.yaml").write_text("collect: {}\n")
    with pytest.raises(LearningError, match=r"a run of another recipe"):
        flip_adapt_run(composed("flip_adapt", TINY_WORLD + [f"nominal={foreign}"]), tmp_path / "b")


def test_when_episode_lengths_differ_from_the_nominal_expect_an_error_naming_the_key(nominal_run, tmp_path):
    nominal, _ = nominal_run
    cfg = composed("flip_adapt", ["env.world.episode_steps=70", f"nominal={nominal}"])
    with pytest.raises(LearningError, match="env.world.episode_steps"):
        flip_adapt_run(cfg, tmp_path)


def test_when_a_choice_is_misspelt_expect_the_cli_to_name_it(recipe, tmp_path):
    proc = recipe("flip_adapt", "nominal=x", "representation=tuft", f"hydra.run.dir={tmp_path / 'a'}")
    assert proc.returncode != 0 and "representation" in proc.stderr


@pytest.mark.parametrize("override, key", [
    ("dmp.n_kernels=0", "dmp.n_kernels"),
    ("dmp.alpha_y=-1", "dmp.alpha_y"),
    ("demo.params.rate_hz=0", "demo.params.rate_hz"),
    ("reward.large.alpha=-1", "reward.large.alpha"),
    ("reward.phi_hz=0", "reward.phi_hz"),
    ("learning.eval_rollouts=0", "learning.eval_rollouts"),
    ("learning.batch=0", "learning.batch"),
    ("learning.rollouts=0", "learning.rollouts"),
    ("learning.rollouts=2", "learning.rollouts"),  # below search.initial_pool=3: no update would ever happen
    ("learning.exploration_rad=[0.01,0.0,0.01]", "learning.exploration_rad"),
    ("seed=-1", "seed"),
    ("sensor_seed=-2", "sensor_seed"),
])
def test_when_a_flip_nominal_value_is_out_of_range_expect_an_error_naming_its_key(override, key, tmp_path):
    with pytest.raises(ValueError, match=key.replace(".", r"\.")) as err:
        flip_nominal_run(composed("flip_nominal", TINY_NOMINAL + [override]), tmp_path)
    assert getattr(err.value, "key", key) == key
    assert not (tmp_path / "checkpoints" / "search.pt").exists()  # nothing ran


@pytest.mark.parametrize("override, key", [
    ("adapt.coupling.n_kernels=0", "adapt.coupling.n_kernels"),
    ("adapt.coupling.width_scale=0", "adapt.coupling.width_scale"),
    ("adapt.goal_std_m=0", "adapt.goal_std_m"),
    ("adapt.coupling_exploration_rad=-0.1", "adapt.coupling_exploration_rad"),
    ("adapt.study_rollouts=0", "adapt.study_rollouts"),
    ("learning.eval_rollouts=0", "learning.eval_rollouts"),
    ("goal=guessed", "goal"),
    ("page=medium", "page"),
    ("seed=-1", "seed"),
])
def test_when_a_flip_adapt_value_is_out_of_range_expect_an_error_naming_its_key(override, key, tmp_path):
    # checked before the nominal run folder is even read (this one does not exist)
    cfg = composed("flip_adapt", TINY_WORLD + [f"nominal={tmp_path / 'nope'}", override])
    with pytest.raises(ValueError, match=key.replace(".", r"\.")) as err:
        flip_adapt_run(cfg, tmp_path / "a")
    assert getattr(err.value, "key", key) == key


def test_flip_adapt_takes_representation_goal_and_page_as_top_level_keys():
    """Issue 9 names the choices ``representation=apical|pca`` and ``goal=known|learned``."""
    cfg = composed("flip_adapt", ["nominal=x", "representation=apical", "goal=learned", "page=small"])
    assert (cfg.representation, cfg.goal, cfg.page) == ("apical", "learned", "small")
    assert "representation" not in cfg.adapt and "goal" not in cfg.adapt
