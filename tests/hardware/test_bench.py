"""tools/bench/hardware.py at a tiny size still runs and prints its figures (it asserts no timings)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_hardware_bench_runs_at_a_tiny_size():
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / "bench" / "hardware.py"), "--quick", "--no-ray"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]
    figures = {r["figure"] for r in rows}
    assert {"loopback_command_round_trip", "control_loop_jitter_cable", "control_loop_jitter_page",
            "tracker_frame_rate", "tracker_error"} <= figures
    assert all("unit" in r for r in rows)
