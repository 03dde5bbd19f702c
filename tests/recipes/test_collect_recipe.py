"""recipes/collect.py as a user runs it: run folder contents, sweeps, config errors."""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import pytest
import torch

from tactrl.data import load_sequence_buffer

from .conftest import ROOT

TINY = ("collect.rollouts=2", "env.world.episode_steps=60", "collect.progress=false")


def test_collect_writes_a_complete_run_folder(recipe, tmp_path):
    out = tmp_path / "run"
    proc = recipe("collect", "env=cable", "seed=3", *TINY, f"hydra.run.dir={out}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (out / ".hydra" / "config.yaml").exists()
    assert list((out / "metrics").rglob("*.csv")), "metrics/ holds the TorchRL CSV logger's scalars"
    for plot in ("coverage.png", "marker_fields.png"):
        assert (out / "plots" / plot).stat().st_size > 10_000
    summary = json.loads((out / "summary.json").read_text())
    assert summary["pairs"] == 120 and summary["episodes"] == 2 and summary["seed"] == 3
    assert summary["sim_seconds"] == pytest.approx(24.0)
    assert summary["wall_seconds"] > 0
    # the buffer on disk reloads and yields 50-step sequences
    buf = load_sequence_buffer(out / "buffer", slice_len=50)
    assert len(buf) == 120
    data = buf[:]
    assert data["observation"].shape == (120, 260) and torch.isfinite(data["observation"]).all()
    seq = buf.sample().reshape(-1, 50)  # the buffer's own batch: 4 sequences of 50
    assert torch.all(seq["collector", "traj_ids"] == seq["collector", "traj_ids"][:, :1])


def test_multirun_sweeps_seeds_in_parallel_with_joblib(recipe, tmp_path):
    sweep = tmp_path / "sweep"
    proc = recipe("collect", "-m", "seed=0,1", *TINY, f"hydra.sweep.dir={sweep}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Joblib" in proc.stdout + proc.stderr
    obs = []
    for job in ("0", "1"):
        assert (sweep / job / ".hydra" / "config.yaml").exists()
        assert json.loads((sweep / job / "summary.json").read_text())["seed"] == int(job)
        obs.append(load_sequence_buffer(sweep / job / "buffer")[:]["observation"])
    assert not torch.equal(obs[0], obs[1])  # different seeds, different data


def test_same_sweep_runs_through_submitit_local(recipe, tmp_path):
    sweep = tmp_path / "sweep"
    proc = recipe("collect", "-m", "seed=0,1", *TINY, f"hydra.sweep.dir={sweep}", "hydra/launcher=submitit_local")
    assert proc.returncode == 0, proc.stderr[-3000:]
    for job in ("0", "1"):
        assert json.loads((sweep / job / "summary.json").read_text())["pairs"] == 120


@pytest.mark.parametrize(
    "override,named",
    [("env.world.stifness=3", "stifness"), ("collect.rollouts=abc", "collect.rollouts"),
     ("collect.rolouts=3", "rolouts"), ("env=cabel", "cabel")],
)
def test_when_override_is_wrong_expect_failure_at_start_naming_the_key(recipe, tmp_path, override, named):
    proc = recipe("collect", override, f"hydra.run.dir={tmp_path / 'run'}")
    assert proc.returncode != 0
    assert named in proc.stderr
    assert not (tmp_path / "run" / "summary.json").exists()


def test_when_parameter_is_out_of_range_expect_error_naming_the_field(recipe, tmp_path):
    proc = recipe("collect", "env.world.cable_rest_length_m=0", f"hydra.run.dir={tmp_path / 'run'}")
    assert proc.returncode != 0 and "cable_rest_length_m" in proc.stderr


def test_slurm_launcher_config_is_available():
    from hydra import compose, initialize_config_dir

    from tactrl.config import register_configs

    register_configs()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("collect", overrides=["hydra/launcher=submitit_slurm"], return_hydra_config=True)
    assert "submitit" in cfg.hydra.launcher._target_.lower()


def test_readme_test_command_is_what_ci_runs():
    readme = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```bash\n(.*?)\n```", readme, flags=re.S)
    test_cmd = next(b for b in blocks if "pytest" in b and "pip install" in b).strip()
    ci = (ROOT / ".ci" / "run").read_text()
    assert test_cmd in ci.splitlines(), f"{test_cmd!r} is not a line of .ci/run"
    main_cmd = next(b for b in blocks if "recipes/" in b and "pip install" in b).strip()
    assert shlex.split(main_cmd)[0] == "python3.11" and Path(ROOT / shlex.split(main_cmd)[-1]).exists()


def test_killed_collection_resumes_to_the_same_dataset(tmp_path):
    """SIGKILL mid-run, then ``resume=true`` in the same folder: same buffer as an uninterrupted run."""
    import os
    import signal
    import subprocess
    import sys
    import time

    args = ["collect.rollouts=8", "env.world.episode_steps=80", "collect.progress=false", "seed=5"]
    script = str(ROOT / "recipes" / "collect.py")
    killed = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, script, *args, f"hydra.run.dir={killed}"], cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    progress = killed / "checkpoints" / "collect.json"
    deadline = time.time() + 600  # a loaded machine is slow, never a reason to kill early
    while proc.poll() is None:
        if progress.exists() and json.loads(progress.read_text() or '{"episodes": 0}')["episodes"] >= 2:
            break
        assert time.time() < deadline, "no checkpoint of 2 episodes within 10 minutes"
        time.sleep(0.02)
    if proc.poll() is not None:
        pytest.skip("the run finished before it could be killed")
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (killed / "summary.json").exists()
    resumed = subprocess.run([sys.executable, script, *args, "resume=true", f"hydra.run.dir={killed}"], cwd=tmp_path,
                             capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    summary = json.loads((killed / "summary.json").read_text())
    assert summary["episodes"] == 8 and summary["resumed_from_episode"] >= 2
    whole = tmp_path / "whole"
    ref = subprocess.run([sys.executable, script, *args, f"hydra.run.dir={whole}"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=300)
    assert ref.returncode == 0, ref.stderr[-3000:]
    a = load_sequence_buffer(killed / "buffer")[:]
    b = load_sequence_buffer(whole / "buffer")[:]
    assert torch.equal(a["next", "observation"], b["next", "observation"])
    assert torch.equal(a["action"], b["action"])
    assert torch.equal(a["collector", "traj_ids"], b["collector", "traj_ids"])  # numbered on, not restarted
    # recordings/: every episode exactly once, as in the uninterrupted run (the interrupted file kept aside)
    from tactrl.record import iter_episodes

    assert list((killed / "recordings").glob("*.mcap.interrupted"))
    got = [e.td for e in iter_episodes(killed / "recordings")]
    want = [e.td for e in iter_episodes(whole / "recordings")]
    assert len(got) == len(want) == 8
    for g, w in zip(got, want):
        assert torch.equal(g["next", "observation"], w["next", "observation"])
        assert torch.equal(g["action"], w["action"])


def test_when_folder_already_has_a_buffer_expect_refusal_without_resume(recipe, tmp_path):
    out = tmp_path / "run"
    assert recipe("collect", *TINY, f"hydra.run.dir={out}").returncode == 0
    before = (out / "summary.json").read_text()
    proc = recipe("collect", *TINY, f"hydra.run.dir={out}")
    assert proc.returncode != 0 and "resume=true" in proc.stderr
    assert (out / "summary.json").read_text() == before  # nothing overwritten


def test_when_buffer_metadata_was_cut_short_expect_resume_from_the_checkpoint(recipe, tmp_path):
    """torchrl writes storage_metadata.json in place; a kill mid-write must not make the run unresumable."""
    out = tmp_path / "run"
    assert recipe("collect", *TINY, "recorder=off", f"hydra.run.dir={out}").returncode == 0
    meta = out / "buffer" / "storage" / "storage_metadata.json"
    meta.write_text(meta.read_text()[:10])
    (out / "summary.json").unlink()
    proc = recipe("collect", *TINY, "recorder=off", "resume=true", f"hydra.run.dir={out}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["episodes"] == 2 and summary["resumed_from_episode"] == 2
    assert len(load_sequence_buffer(out / "buffer")) == 120
