"""recipes/replay.py on a recording made by recipes/collect.py: buffer, determinism check, statistics."""

from __future__ import annotations

import json
import subprocess
import sys

import torch

from tactrl.data import load_sequence_buffer
from tactrl.record import McapDataset, inspect_recording, iter_episodes, read_meta

TRAJ_KEY = McapDataset.TRAJ_KEY

from .conftest import ROOT

TINY = ("collect.rollouts=2", "env.world.episode_steps=20", "collect.progress=false", "collect.slice_len=10")


def test_collect_records_by_default_and_replay_reproduces_it(recipe, tmp_path):
    run = tmp_path / "collect"
    proc = recipe("collect", "seed=4", *TINY, f"hydra.run.dir={run}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    rec = run / "recordings" / "collect.mcap"
    info = inspect_recording(rec)
    assert info["status"] == "complete" and info["episodes"] == {"begun": 2, "ended": 2, "cut": 0}
    topics = {c["topic"]: c for c in info["channels"]}
    assert topics["/tactile/markers"]["shape"] == [130, 2] and topics["/tactile/markers"]["messages"] == 2 * 21
    assert abs(topics["/observation"]["rate_hz"] - 5.0) < 1e-6
    meta = read_meta(rec)
    assert meta.config["seed"] == 4 and meta.config["env"]["world"]["episode_steps"] == 20
    assert {"params.json", "mjcf/scene.xml", "mjcf/cable.xml"} <= set(meta.attachments)
    # the recording holds exactly what went into the collect run's buffer
    buf = load_sequence_buffer(run / "buffer", slice_len=10)[:]
    eps = list(iter_episodes(rec))
    assert sum(e.length for e in eps) == len(buf) == 40
    got = torch.cat([e.td for e in eps])
    for key in ("observation", ("next", "observation"), "action", ("next", "state", "cable_tension"), TRAJ_KEY):
        assert torch.equal(got.get(key), buf.get(key)), key
    # and trains from disk
    ds = McapDataset(run / "recordings", slice_len=10, root=tmp_path / "ds")
    seq = ds.sample().reshape(-1, 10)
    assert (seq[TRAJ_KEY] == seq[TRAJ_KEY][:, :1]).all()

    out = tmp_path / "replay"
    proc = recipe("replay", f"recordings={run / 'recordings'}", "slice_len=10", "rerun_episodes=-1",
                  f"hydra.run.dir={out}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["buffer"]["transitions"] == 40 and summary["buffer"]["episodes"] == 2
    assert summary["buffer"]["sampled_sequences_within_one_episode"] is True
    assert len(load_sequence_buffer(out / "buffer", slice_len=10)) == 40
    rerun = summary["rerun"]
    assert rerun["episodes"] == 2 and rerun["steps"] == 40 and rerun["reset"] == ["episode_seed"]
    # same seed, same actions, same physics: floating-point noise at most (it is exactly 0 on one machine)
    assert rerun["max_abs_deviation"] <= 1e-6, rerun
    assert {"observation", "tactile/markers", "state/cable_tension", "time/sim"} <= set(rerun["max_abs_deviation_by_key"])
    assert all(v == 0 for v in rerun["mismatched_flags"].values()), rerun["mismatched_flags"]
    chans = summary["channels"]
    assert chans["/observation"]["messages"] == 42 and chans["/action"]["messages"] == 40
    want = torch.cat([eps[0].td["observation"], eps[0].td["next", "observation"][-1:],
                      eps[1].td["observation"], eps[1].td["next", "observation"][-1:]]).double()
    assert abs(chans["/observation"]["mean"] - want.mean().item()) < 1e-9
    assert abs(chans["/observation"]["max"] - want.max().item()) < 1e-12

    # tools/mcap_info.py on the same file: complete, exit status 0, the channels listed
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / "mcap_info.py"), str(rec)], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "status:    complete" in proc.stdout and "/tactile/markers" in proc.stdout and "130x2" in proc.stdout


def test_replay_rejects_a_missing_recording(recipe, tmp_path):
    proc = recipe("replay", f"recordings={tmp_path / 'nope.mcap'}", f"hydra.run.dir={tmp_path / 'out'}")
    assert proc.returncode != 0 and "no such recording" in proc.stderr
