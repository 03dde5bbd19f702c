"""collect.backend=ray: the collect recipe's envs as 2 Ray workers (torchrl's RayCollector) on a local Ray
instance give the same dataset as the local collector with the same seed."""

from __future__ import annotations

import importlib.util
import json

import pytest
import torch

from tactrl.data import load_sequence_buffer
from tactrl.record import iter_episodes

from tests.recipes.conftest import run_recipe

pytestmark = [
    pytest.mark.slow,  # a local Ray instance and two workers take ~20-40 s to start on 2 cores
    pytest.mark.skipif(importlib.util.find_spec("ray") is None,
                       reason="ray is not installed (optional extra: pip install -e '.[ray]')"),
]

TINY = ("env=cable", "seed=11", "collect.rollouts=5", "env.world.episode_steps=30", "collect.progress=false",
        "collect.slice_len=10")


def test_ray_backend_with_two_workers_gives_the_local_collectors_dataset(tmp_path):
    def recipe(*args, timeout):
        return run_recipe(*args, cwd=tmp_path, timeout=timeout)

    local, dist = tmp_path / "local", tmp_path / "ray"
    p = recipe("collect", *TINY, f"hydra.run.dir={local}", timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    p = recipe("collect", *TINY, "collect.backend=ray", "collect.num_envs=2", f"hydra.run.dir={dist}", timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    a = load_sequence_buffer(local / "buffer", slice_len=10)[:]
    b = load_sequence_buffer(dist / "buffer", slice_len=10)[:]
    assert len(a) == len(b) == 150  # 5 episodes: 2 rounds of 2 workers and one of 1 (the spare dropped)
    for key in ("observation", ("next", "observation"), "action", ("next", "state", "cable_tension"),
                ("meta", "episode_seed"), ("collector", "traj_ids")):
        assert torch.equal(a.get(key), b.get(key)), key
    got = [e.td for e in iter_episodes(dist / "recordings")]
    want = [e.td for e in iter_episodes(local / "recordings")]
    assert len(got) == len(want) == 5
    for g, w in zip(got, want):
        assert torch.equal(g["next", "observation"], w["next", "observation"])
    assert json.loads((dist / "summary.json").read_text())["pairs"] == 150
