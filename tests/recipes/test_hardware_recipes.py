"""recipes/collect.py env=hardware_cable and recipes/replay.py against the loopback robot server, unchanged."""

from __future__ import annotations

import json
import math

import pytest
import torch

from tactrl.data import load_sequence_buffer
from tactrl.hardware import loopback_request, start_loopback
from tactrl.record import iter_episodes, read_meta


@pytest.fixture(scope="module")
def server():
    with start_loopback("cable") as s:
        yield s


def test_collect_and_replay_run_against_the_loopback_server(recipe, tmp_path, server):
    run = tmp_path / "collect"
    proc = recipe("collect", "env=hardware_cable", f"env.robot.address={server.address}", "seed=2",
                  "collect.rollouts=2", "env.world.episode_steps=10", "env.world.settle_s=0.1", "env.world.move_s=0.2",
                  "env.tactile.gelsight.reference_frames=3", "collect.progress=false", "collect.slice_len=5",
                  f"hydra.run.dir={run}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((run / "summary.json").read_text())
    assert summary["pairs"] == 20 and summary["episodes"] == 2
    assert summary["sim_seconds"] == pytest.approx(4.0)
    assert summary["wall_seconds"] >= 4.0  # real time: never faster than the robot's clock
    assert (run / "plots" / "coverage.png").exists()  # the served world provides the ground truth
    buf = load_sequence_buffer(run / "buffer", slice_len=5)[:]
    assert buf["observation"].shape == (20, 260) and torch.isfinite(buf["observation"]).all()
    assert ("time", "wall") in buf["next"].keys(True) and ("time", "jitter") in buf["next"].keys(True)
    d = buf["next", "state", "cable_length"]
    assert (d >= 0.20 - 0.005).all() and (d <= 0.32 + 0.005).all()  # the workspace held
    speed = torch.linalg.norm(buf["next", "safety", "applied_action"], dim=-1)
    assert (speed <= 0.05 + 1e-6).all()
    eps = list(iter_episodes(run / "recordings"))
    assert len(eps) == 2 and sum(e.length for e in eps) == 20
    meta = read_meta(run / "recordings" / "collect.mcap")
    assert meta.config["env"]["_target_"] == "tactrl.hardware.HardwareEnv"
    assert meta.config["env"]["tactile"]["gelsight"]["address"] == server.address  # resolved, so replay reconnects

    out = tmp_path / "replay"
    proc = recipe("replay", f"recordings={run / 'recordings'}", "slice_len=5", "rerun_episodes=1",
                  f"hydra.run.dir={out}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    rs = json.loads((out / "summary.json").read_text())
    assert rs["buffer"]["transitions"] == 20 and rs["buffer"]["episodes"] == 2
    rerun = rs["rerun"]  # re-run on the real-time loopback: the same commands, a new run of the world
    assert rerun["episodes"] == 1 and rerun["steps"] == 10 and rerun["reset"] == ["episode_seed"]
    assert math.isfinite(rerun["max_abs_deviation_by_key"]["observation"])
    assert rerun["max_abs_deviation_by_key"]["time/sim"] == 0.0  # the nominal clock is the same
    assert rs["channels"]["/time/wall"]["messages"] == 22
    assert not loopback_request(server.address, {"op": "stats"})["moving"]


def compose_collect(*overrides: str):
    from hydra import compose, initialize_config_dir

    from tactrl.config import register_configs

    from .conftest import ROOT

    register_configs()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return compose("collect", overrides=list(overrides))


def test_when_hardware_collection_asks_for_several_envs_expect_refusal_naming_the_key():
    from tactrl.data._ray import check_collect_backend

    with pytest.raises(ValueError, match="collect.num_envs"):
        check_collect_backend(compose_collect("env=hardware_cable", "collect.num_envs=2"))
    with pytest.raises(ValueError, match="collect.backend"):
        check_collect_backend(compose_collect("collect.backend=spark"))


def test_when_a_limit_is_nan_in_the_config_expect_failure_at_start_naming_it():
    from hydra.utils import instantiate

    cfg = compose_collect("env=hardware_cable", "env.robot.address=tcp://127.0.0.1:9", "env.limits.max_speed_m_per_s=nan")
    with pytest.raises(Exception, match="CableLimits.max_speed_m_per_s must be finite"):
        instantiate(cfg.env, _convert_="object")  # fails before any driver connects


def test_when_a_config_key_is_misspelt_expect_failure_naming_it():
    with pytest.raises(Exception, match="watchdg_s"):
        compose_collect("env=hardware_cable", "env.limits.watchdg_s=0.2")
