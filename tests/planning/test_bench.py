"""tools/bench/mpc.py at its tiny size: every figure family is printed as a JSON line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow  # ~40 s on the shared 2-core machine: it fits a small GP and solves both modes
def test_bench_quick_prints_every_figure(tmp_path):
    res = subprocess.run([sys.executable, str(ROOT / "tools" / "bench" / "mpc.py"), "--quick", "--cache-dir",
                          str(tmp_path)], capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert res.returncode == 0, res.stderr[-3000:]
    rows = [json.loads(line) for line in res.stdout.splitlines() if line.startswith("{")]
    figures = {(r["figure"], r.get("mode")) for r in rows}
    for mode in ("fast", "exact"):
        assert ("solve_ms", mode) in figures and ("closed_loop", mode) in figures
        assert ("solver_iterations", mode) in figures and ("build_s", mode) in figures
    assert ("gpytorch_rollout_ms", None) in figures
    warm = [r for r in rows if r["figure"] == "solve_ms" and r["phase"] == "warm"]
    assert all(r["ratio"] > 0 and r["reference"] == "gpytorch_rollout_ms" for r in warm)
