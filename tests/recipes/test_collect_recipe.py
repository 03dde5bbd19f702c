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
    seq = buf.sample(100).reshape(2, 50)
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
