"""recipes/cable_pipeline.py and recipes/run_mpc.py on tiny cable-world data (collect -> RSSM -> SVGP -> MPC)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir

from tactrl.config import ConfigError, register_configs
from tactrl.data import cable_pipeline_run, draw_pairs, run_mpc_run
from tactrl.envs import CableEnv
from tactrl.models import CheckpointMismatchError, load_world_model, save_world_model
from tactrl.planning import ClosedLoopParams, PlannerConfigError

from .conftest import ROOT

CONF = str(ROOT / "conf")
TINY_MPC = ["loop.episodes=2", "loop.max_iterations=2", "planner.horizon=6", "loop.position_max_steps=40",
            "loop.settle_steps=2", "progress=false", "plots.episodes=2"]
TINY = {
    "collect": ["collect.rollouts=3", "env.world.episode_steps=60", "collect.progress=false", "collect.plot_fields=0"],
    "world_model": ["data.window=20", "world_model.epochs=2", "world_model.batch_size=4",
                    "world_model.batches_per_epoch=2", "world_model.encoder_cells=[32,16]",
                    "world_model.decoder_cells=[16,32]", "latent_gp.epochs=1", "latent_gp.num_inducing=8",
                    "latent_gp.batches_per_epoch=2", "eval.windows=[10,20]", "eval.sequences=20",
                    "data.val_sequences=10", "progress=false", "plots.enabled=false"],
    "latent_gp": ["latent_gp.epochs=2", "latent_gp.num_inducing=16", "latent_gp.batches_per_epoch=2",
                  "eval.windows=[10,20]", "eval.sequences=20", "progress=false", "plots.enabled=false"],
    "mpc": TINY_MPC,
}


def _stages_override(stages: dict[str, list[str]]) -> list[str]:
    return [f"stages.{k}=[{','.join(_quote(o) for o in v)}]" for k, v in stages.items()]


def _quote(o: str) -> str:
    return f"'{o}'"  # Hydra: a list element holding '=' is a quoted string


def _pipeline(run: Path, extra: list[str] = (), stages: dict[str, list[str]] = TINY) -> dict:
    register_configs()
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        cfg = compose(config_name="cable_pipeline", overrides=[*_stages_override(stages), *extra])
        return cable_pipeline_run(cfg, run)


def _run_mpc(run: Path, overrides: list[str]) -> dict:
    register_configs()
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        return run_mpc_run(compose(config_name="run_mpc", overrides=overrides), run)


@pytest.fixture(scope="module")
def pipeline(tmp_path_factory) -> tuple[Path, dict]:
    run = tmp_path_factory.mktemp("pipeline")
    return run, _pipeline(run)


def test_pipeline_runs_every_stage_and_reports_the_mpc_figures(pipeline):
    run, summary = pipeline
    for stage, f in (("collect", "buffer"), ("world_model", "checkpoints/world_model.pt"),
                     ("latent_gp", "checkpoints/latent_gp.pt"), ("mpc", "recordings/run_mpc.mcap"),
                     ("mpc", "plots/latent_plans.png"), ("mpc", "plots/plan_consistency.png")):
        assert (run / stage / f).exists(), (stage, f)
        assert (run / stage / ".hydra" / "config.yaml").is_file()
    on_disk = json.loads((run / "summary.json").read_text())
    mpc = json.loads((run / "mpc" / "summary.json").read_text())
    for s in (on_disk, mpc):
        assert s["episodes"] == 2 and 0.0 <= s["success_rate"] <= 1.0
        assert set(s["final_error"]) == {"d_mm", "alpha_deg"} and set(s["solve_ms"]) == {"fast"}
        assert set(s["solve_ms"]["fast"]) == {"median", "p95"}
        assert s["solve_ms"]["fast"]["p95"] >= s["solve_ms"]["fast"]["median"] > 0
        assert 1 <= s["median_iterations"] <= 2
    eps = mpc["per_mode"]["fast"]["episode_results"]
    for e in eps:
        # success means the filtered latent came within the tolerance (0.1) of the encoded goal
        assert e["success"] == (e["final_latent_distance"] < 0.1)
        assert e["final_error"]["d_mm"] == pytest.approx(1e3 * abs(e["final"]["d_m"] - e["goal"]["d_m"]))
    assert list((run / "mpc" / "metrics").rglob("*.csv"))
    assert set(on_disk["stages"]) == {"collect", "world_model", "latent_gp", "mpc"}
    assert on_disk["wall_seconds"] > 0 and on_disk["cpu_seconds"] > 0


def test_recording_carries_the_plan_channels(pipeline):
    from tactrl.record import McapDataset

    run, _ = pipeline
    td = McapDataset(run / "mpc" / "recordings")[:]
    keys = {k if isinstance(k, str) else "/".join(k) for k in td.keys(True, True)}
    assert {"plan/mean", "plan/cov", "plan/status", "plan/solve_ms", "loop/phase"} <= keys
    status = td["plan", "status"].reshape(-1)
    phase = td["loop", "phase"].reshape(-1)
    assert bool((status[phase == 3] >= 0).all()) and bool((status[phase < 3] == -1).all())
    assert td["plan", "mean"].shape[-2:] == (7, 2) and td["plan", "cov"].shape[-3:] == (7, 2, 2)


def test_when_resumed_expect_finished_stages_skipped(pipeline):
    run, first = pipeline
    again = _pipeline(run, ["resume=true"])
    assert all(s["skipped"] for s in again["stages"].values())
    assert again["success_rate"] == first["success_rate"]


def test_when_pipeline_folder_exists_without_resume_expect_refusal(pipeline):
    with pytest.raises(FileExistsError, match="resume=true"):
        _pipeline(pipeline[0])


def test_when_a_stage_override_is_misspelt_expect_failure_before_any_stage(tmp_path):
    bad = {**TINY, "mpc": [*TINY_MPC, "loop.toleranse=0.2"]}
    with pytest.raises(ConfigError, match="toleranse"):
        _pipeline(tmp_path / "p", stages=bad)
    assert not (tmp_path / "p" / "collect").exists()


def test_run_mpc_resume_continues_after_the_last_episode(pipeline, tmp_path):
    run, _ = pipeline
    mpc = run / "mpc"
    wiring = [f"checkpoint={run / 'world_model'}", f"latent_gp_run={run / 'latent_gp'}"]
    first = json.loads((mpc / "summary.json").read_text())["per_mode"]["fast"]["episode_results"]
    extended = _run_mpc(mpc, [*TINY_MPC, "loop.episodes=3", "resume=true", *wiring])
    eps = extended["per_mode"]["fast"]["episode_results"]
    assert extended["episodes"] == 3 and eps[:2] == first  # the finished episodes are kept, not re-run
    with pytest.raises(FileExistsError, match="resume=true"):
        _run_mpc(mpc, [*TINY_MPC, *wiring])


def test_when_latent_gp_belongs_to_another_world_model_expect_mismatch_named(pipeline, tmp_path):
    run, _ = pipeline
    model = load_world_model(run / "world_model")
    with torch.no_grad():
        next(model.parameters()).add_(0.01)
    save_world_model(tmp_path / "other" / "checkpoints" / "world_model.pt", model)
    with pytest.raises(CheckpointMismatchError, match="state hash"):
        _run_mpc(tmp_path / "mpc", [*TINY_MPC, f"checkpoint={tmp_path / 'other'}",
                                    f"latent_gp_run={run / 'latent_gp'}"])


@pytest.mark.parametrize("override, key", [("loop.tolerance=0", "loop.tolerance"),
                                           ("env.world.episode_steps=100", "env.world.episode_steps"),
                                           ("planner.max_speed_m_per_s=0.08", "planner.max_speed_m_per_s"),
                                           ("modes=[fast,slow]", "modes"), ("seed=-1", "seed")])
def test_when_a_setting_is_out_of_range_expect_its_key_named(pipeline, tmp_path, override, key):
    run, _ = pipeline
    with pytest.raises((ConfigError, PlannerConfigError), match=key.replace(".", r"\.")):
        _run_mpc(tmp_path / "mpc", [*TINY_MPC, f"checkpoint={run / 'world_model'}", override])
    assert not (tmp_path / "mpc" / "checkpoints").exists()


def test_pairs_lie_inside_the_margins_and_apart():
    env = CableEnv(seed=0)
    loop = ClosedLoopParams(episodes=50, min_separation_m=0.05)
    pairs = draw_pairs(env.workspace, 50, loop, seed=3)
    ws = env.workspace
    for p, q in pairs:
        for d, a in (p, q):
            assert ws.d_min + 0.01 <= d <= ws.d_max - 0.01
            assert ws.alpha_min + math.radians(5) <= a <= ws.alpha_max - math.radians(5)
        assert np.hypot(*(ws.to_xy(*p) - ws.to_xy(*q))) >= 0.05
    assert pairs == draw_pairs(env.workspace, 50, loop, seed=3)  # seeded
    assert pairs != draw_pairs(env.workspace, 50, loop, seed=4)


def test_positioning_reaches_the_target_configuration():
    """The goal is encoded where the gripper really is: the privileged controller must get there (to 2 mm) despite
    the executed-motion errors (gain, heading, drift, ringing) of the cable env."""
    from tactrl.data._mpc_run import _Episode

    class Still:  # a filter stand-in: the test is about the physical positioning
        def observe(self, td):
            td.set(("plan", "latent"), torch.zeros(2))
            return np.zeros(2), np.eye(2)

    env = CableEnv(seed=1)
    ep = _Episode(env, Still(), horizon=4, n_x=2)
    loop = ClosedLoopParams(settle_steps=2)
    for target in ((0.30, math.radians(-40)), (0.22, math.radians(35))):
        (d, a), _ = ep.position(target, loop, "to_goal")
        xy = env.workspace.to_xy(*target)
        got = ep.td.get(("state", "gripper_xy")).numpy()
        assert np.hypot(*(got - xy)) < 3e-3  # 2 mm tolerance + settling steps' drift
        assert abs(d - target[0]) < 0.01 and abs(a - target[1]) < math.radians(3)  # the cable follows the grip
