"""tools/mcap_info.py (complete vs recoverable, --recover) and a tiny run of tools/bench/recorder.py."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tactrl.record import Recorder

from .conftest import make_episodes

ROOT = Path(__file__).resolve().parents[2]


def _info(*args):
    return subprocess.run([sys.executable, str(ROOT / "tools" / "mcap_info.py"), *map(str, args)],
                          capture_output=True, text=True, timeout=120)


def test_mcap_info_tells_complete_from_recoverable_and_recovers(tmp_path):
    with Recorder(tmp_path / "r.mcap", chunk_size=1024, multirate={"tactile/pac": (-1, 2200)}) as rec:
        rec.write(make_episodes(2, 20, dt=0.01, multirate_pac=True))
    proc = _info("--json", tmp_path / "r.mcap")
    assert proc.returncode == 0, proc.stderr
    info = json.loads(proc.stdout)
    assert info["status"] == "complete" and info["episodes"]["ended"] == 2
    pac = next(c for c in info["channels"] if c["topic"] == "/tactile/pac")
    assert pac["messages"] == 2 * 21 * 22 and pac["message_shape"] == [2] and pac["rate_hz"] > 1000
    raw = (tmp_path / "r.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(raw[: len(raw) // 2])
    proc = _info(tmp_path / "cut.mcap")
    assert proc.returncode == 1 and "recoverable" in proc.stdout and "lost:" in proc.stdout
    proc = _info("--recover", tmp_path / "fixed.mcap", tmp_path / "cut.mcap")
    assert proc.returncode == 0 and "recovered" in proc.stdout and "status:    complete" in proc.stdout
    (tmp_path / "junk.mcap").write_bytes(b"junk")
    assert _info(tmp_path / "junk.mcap").returncode == 2


@pytest.mark.slow
def test_recorder_benchmark_runs_and_prints_json_lines():
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / "bench" / "recorder.py"), "--episodes", "1",
                           "--steps", "20", "--repeats", "1"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = [json.loads(line) for line in proc.stdout.splitlines()]
    assert {r["figure"] for r in rows} == {"recorder_payload_throughput", "collection_throughput_recorder_on"}
    assert all(r["value"] > 0 and r["reference"] > 0 for r in rows)
