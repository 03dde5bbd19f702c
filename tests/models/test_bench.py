"""tools/bench/world_models.py keeps working (run at a tiny size; no timing is asserted)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import torch

BENCH = Path(__file__).resolve().parents[2] / "tools" / "bench" / "world_models.py"


def test_world_models_bench_runs_at_a_tiny_size(capsys):
    spec = importlib.util.spec_from_file_location("bench_world_models", BENCH)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    assert bench.svgp_throughput(batch=32, batches=1) > 0
    frames = bench.EpisodeFrames.from_transitions(bench.synthetic_transitions(2, 60, seed=0))
    assert bench.static_throughput(frames, batch=16, batches=1) > 0
    bench.latencies(calls=5)
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert {r["figure"] for r in rows} == {"rssm_filter_step_latency_batch1", "svgp_mean_var_latency_batch1"}
    assert all(r["value"] > 0 and r["ratio"] > 0 for r in rows)
    torch.set_num_threads(1)
