"""tools/bench/policy_search.py at a tiny size: every figure is emitted as JSON, and a registered
objective (as the page task will register one) runs through the same loop."""

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def _bench():
    spec = importlib.util.spec_from_file_location("policy_search_bench", ROOT / "tools" / "bench" / "policy_search.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses resolve annotations through sys.modules
    spec.loader.exec_module(mod)
    return mod


def test_tiny_run_emits_every_figure(capsys, tmp_path):
    bench = _bench()
    rows = bench.main(["--functions", "sphere", "rosenbrock", "--dims", "3", "--seeds", "0", "--budget-per-dim", "30",
                       "--update-dim", "4", "--updates", "3", "--pools", "40", "--surrogate-dim", "4",
                       "--surrogate-at", "1", "--plot-dir", str(tmp_path)])
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert lines == json.loads(json.dumps(rows))
    figures = {r["figure"] for r in rows}
    assert figures == {"more_update_ms", "more_surrogate_r2", "reward_vs_evaluations", "reward_vs_evaluations_summary"}
    summary = [r for r in rows if r["figure"] == "reward_vs_evaluations_summary" and r["algorithm"] == "more"]
    assert all(r["reference"] == "cmaes" and np.isfinite(r["ratio_to_reference"]) for r in summary)
    curves = [r for r in rows if r["figure"] == "reward_vs_evaluations"]
    assert all(r["curve"][-1][0] == r["budget"] == 90 for r in curves)
    assert (tmp_path / "rosenbrock_3d.png").stat().st_size > 0


def test_a_registered_objective_runs_through_the_same_loop():
    bench = _bench()
    calls = []

    @bench.register_objective("expensive")
    def _make(dim, seed):
        def reward(x):
            calls.append(len(x))
            return -np.sum((x - 1.0) ** 2, axis=1)

        return bench.Objective("expensive", dim, reward, np.zeros(dim), np.eye(dim), cheap_mean=False)

    rows = bench.main(["--only", "curves", "--functions", "expensive", "--dims", "2", "--seeds", "0",
                       "--budget-per-dim", "30"])
    assert sum(calls) == 2 * 60  # the budget exactly, per algorithm: the mean was never evaluated
    assert all(np.isnan(r["final_cost_at_mean"]) for r in rows if r["figure"] == "reward_vs_evaluations")
