"""The collect job's run folder: config checked at start, foreign files never deleted, resume exact."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir

from tactrl.config import ConfigError, register_configs
from tactrl.data import collect_run, load_sequence_buffer
from tactrl.record import McapDataset

ROOT = Path(__file__).resolve().parents[2]
TINY = ["env.world.episode_steps=20", "collect.rollouts=3", "collect.progress=false", "collect.slice_len=5",
        "collect.plot_fields=0", "seed=4"]


def cfg(*overrides: str):
    register_configs()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return compose("collect", overrides=[*TINY, *overrides])


def _tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("resume", [False, True])
def test_when_buffer_folder_holds_foreign_files_expect_refusal_and_nothing_deleted(tmp_path, resume):
    (tmp_path / "buffer" / "storage").mkdir(parents=True)
    (tmp_path / "buffer" / "notes.txt").write_text("precious")
    (tmp_path / "buffer" / "storage" / "calib.npy").write_bytes(b"\x93NUMPY")
    with pytest.raises(FileExistsError, match="buffer holds files tactrl did not write"):
        collect_run(cfg(f"resume={str(resume).lower()}"), tmp_path)
    assert (tmp_path / "buffer" / "notes.txt").read_text() == "precious"
    assert (tmp_path / "buffer" / "storage" / "calib.npy").read_bytes() == b"\x93NUMPY"


def test_when_folder_is_not_a_tactrl_run_expect_refusal_naming_it(tmp_path):
    (tmp_path / "thesis.tex").write_text("precious")
    with pytest.raises(FileExistsError, match=f"{tmp_path} is not empty and not a tactrl run folder"):
        collect_run(cfg(), tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["thesis.tex"]


@pytest.mark.parametrize("override,key", [
    ("collect.rollouts=-1", "collect.rollouts"), ("collect.num_envs=0", "collect.num_envs"),
    ("collect.slice_len=1000", "collect.slice_len"), ("recorder.chunk_kib=0", "recorder.chunk_kib"),
    ("+recorder.multirate.observation={axis: 1, rate_hz: 100}", "recorder.multirate.observation.axis"),
    ("env=page_flip", "env"), ("recorder.compression=brotli", "recorder.compression"), ("seed=-1", "seed"),
])
def test_when_a_config_value_is_out_of_range_expect_config_error_naming_the_key_and_no_run_content(
        tmp_path, override, key):
    with pytest.raises(ConfigError, match=rf"^{key}: expected") as err:
        collect_run(cfg(override), tmp_path)
    assert "\n" not in str(err.value)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("override,key", [
    ("+recorder.multirate.observation={axis: 0, rate_hz: 10, align: middle}", "recorder.multirate.observation.align"),
    ("+recorder.multirate.observation={axis: 0.7, rate_hz: 10}", "recorder.multirate.observation.axis"),
    ("+recorder.multirate.observation={axis: 0, rate_hz: abc}", "recorder.multirate.observation.rate_hz"),
    ("collect.backend=foo", "collect.backend"), ("env.world.episode_steps=0", "env.world.episode_steps"),
])
def test_when_a_multirate_backend_or_env_value_is_bad_expect_config_error_naming_the_key_and_no_run_content(
        tmp_path, override, key):
    with pytest.raises(ConfigError, match=rf"^{key}[: ]") as err:
        collect_run(cfg(override), tmp_path)
    assert "\n" not in str(err.value)
    assert list(tmp_path.iterdir()) == []


def test_when_the_live_port_is_taken_expect_config_error_naming_it_and_no_run_content(tmp_path):
    import socket

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(ConfigError, match=rf"^recorder.live_port: expected a port free .* got {port}$"):
            collect_run(cfg("recorder.live=true", f"recorder.live_port={port}"), tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_when_the_recipe_gets_an_out_of_range_value_expect_one_line_and_no_partial_run_folder(tmp_path):
    run = tmp_path / "run"
    proc = subprocess.run([sys.executable, str(ROOT / "recipes" / "collect.py"), "collect.rollouts=-1",
                           f"hydra.run.dir={run}"], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines()[-1].startswith("error: collect.rollouts: expected"), proc.stderr
    assert "Traceback" not in proc.stderr
    assert sorted(p.name for p in run.iterdir()) <= [".hydra", "collect.log"]


def _killed_after(monkeypatch, batches: int):
    """Make the collect job die (KeyboardInterrupt) at its checkpoint after ``batches`` batches."""
    from tactrl.data import _run

    real, calls = _run.atomic_write_json, [0]

    def dying(path, obj):
        calls[0] += 1
        if calls[0] > batches:
            raise KeyboardInterrupt
        return real(path, obj)

    monkeypatch.setattr(_run, "atomic_write_json", dying)


def test_when_a_run_is_resumed_expect_recordings_and_buffer_to_read_as_an_uninterrupted_run(tmp_path, monkeypatch):
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    whole.mkdir(), killed.mkdir()
    collect_run(cfg(), whole)
    with monkeypatch.context() as m:
        _killed_after(m, 2)
        with pytest.raises(KeyboardInterrupt):
            collect_run(cfg(), killed)
    summary = collect_run(cfg("resume=true"), killed)
    assert summary["resumed_from_episode"] == 2 and summary["episodes"] == 3
    a, b = load_sequence_buffer(killed / "buffer")[:], load_sequence_buffer(whole / "buffer")[:]
    assert torch.equal(a["next", "observation"], b["next", "observation"]) and torch.equal(a["action"], b["action"])
    got = McapDataset(killed / "recordings", root=tmp_path / "ds_killed")[:]  # one dataset: no extra /index
    want = McapDataset(whole / "recordings", root=tmp_path / "ds_whole")[:]
    assert set(got.keys(True, True)) == set(want.keys(True, True)) and "index" not in got.keys()
    for k in want.keys(True, True):
        assert torch.equal(got[k], want[k]), k


@pytest.mark.parametrize("envs", [[], ["collect.num_envs=2", "collect.parallel=false"]], ids=["1_env", "2_envs"])
def test_when_resume_is_asked_of_a_finished_run_expect_its_recording_untouched(tmp_path, envs):
    # 3 rollouts on 2 envs: the last round is short, and the run is still finished
    collect_run(cfg(*envs), tmp_path)
    before = _tree(tmp_path / "recordings")
    summary = collect_run(cfg("resume=true", *envs), tmp_path)
    assert summary["episodes"] == 3 and summary["resumed_from_episode"] == 3 and _tree(tmp_path / "recordings") == before
    assert json.loads((tmp_path / "summary.json").read_text())["pairs"] == 60


def test_when_flip_demos_gets_a_negative_seed_expect_config_error_naming_seed_and_no_run_content(tmp_path):
    from tactrl.data import flip_demos_run

    register_configs()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        bad = compose("flip_demos", overrides=["seed=-3", "flip.rollouts=1", "flip.pages=[small]"])
    with pytest.raises(ConfigError, match=r"^seed: expected an integer seed >= 0, got -3$"):
        flip_demos_run(bad, tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_when_the_cable_env_has_no_ground_truth_expect_the_marker_field_plots_still_written(tmp_path):
    """A robot without motion capture (env=hardware_cable, no ("state", cable_*) keys): no coverage plot, but
    the marker fields (titled by time only) are drawn from ("tactile","markers") alone."""
    from tensordict import TensorDict

    from tactrl.data._run import _cable_plots
    from tactrl.runs import RunDir
    from tactrl.sensors import marker_grid_mm

    grid = marker_grid_mm(10, 13, 1.5)
    n = 6
    nxt = TensorDict({("tactile", "markers"): torch.randn(n, 130, 2) * 0.1,
                      ("time", "sim"): torch.arange(1, n + 1, dtype=torch.float64)[:, None] * 0.2,
                      ("state", "gripper_xy"): torch.zeros(n, 2)}, [n])
    run = RunDir(tmp_path / "run")
    _cable_plots(run, TensorDict({"next": nxt}, [n]), grid, episode_steps=n, step_s=0.2, n_fields=3)
    assert (run.plots / "marker_fields.png").stat().st_size > 0
    assert not (run.plots / "coverage.png").exists()
    # with ground truth both are drawn
    for k in ("cable_length", "cable_angle", "cable_tension"):
        nxt["state", k] = torch.rand(n, 1)
    run2 = RunDir(tmp_path / "run2")
    _cable_plots(run2, TensorDict({"next": nxt}, [n]), grid, episode_steps=n, step_s=0.2, n_fields=3)
    assert (run2.plots / "marker_fields.png").exists() and (run2.plots / "coverage.png").exists()


def test_when_recording_is_off_expect_the_envs_mjcf_never_read(tmp_path):
    from omegaconf import OmegaConf

    from tactrl.data._run import open_configured_recorder

    class Env:  # a scene MuJoCo loads but this machine cannot read back: recording off must not care
        def mjcf_attachments(self):
            raise AssertionError("mjcf read with recording off")

    assert open_configured_recorder(None, tmp_path, env=Env()) is None
    assert open_configured_recorder(OmegaConf.create({"kind": "off"}), tmp_path, env=Env()) is None
    with pytest.raises(AssertionError, match="recording off"):  # on: read, into the recording's attachments
        open_configured_recorder(OmegaConf.create({"kind": "mcap"}), tmp_path, env=Env())
    assert not list(tmp_path.iterdir())
