"""tools/mcap_info.py (complete vs recoverable, --recover) and a tiny run of tools/bench/recorder.py."""

from __future__ import annotations

import contextlib
import importlib.util
import io
import json
import subprocess
import sys
from pathlib import Path

import pytest

from tactrl.record import Recorder, RecordingError, recover

from .conftest import make_episodes

ROOT = Path(__file__).resolve().parents[2]


def _load_mcap_info():
    spec = importlib.util.spec_from_file_location("mcap_info", ROOT / "tools" / "mcap_info.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


MCAP_INFO = _load_mcap_info()


def _info(*args):
    """``tools/mcap_info.py ARGS`` in this process (its ``main``; the ``__main__`` wrapper is run as a command in
    the broken-pipe test): ``(returncode, stdout, stderr)``."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = MCAP_INFO.main([str(a) for a in args])
    return subprocess.CompletedProcess(args, code, out.getvalue(), err.getvalue())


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


def test_mcap_info_recover_of_an_unreadable_file_says_so_and_exits_2(tmp_path):
    (tmp_path / "junk.mcap").write_bytes(b"junk")
    proc = _info("--recover", tmp_path / "out" / "fixed.mcap", tmp_path / "junk.mcap")
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and str(tmp_path / "junk.mcap") in lines[0]
    assert not (tmp_path / "out" / "fixed.mcap").exists()
    assert not (tmp_path / "out" / ".fixed.mcap.tmp").exists()


def test_recover_leaves_no_temp_file_when_it_fails(tmp_path, monkeypatch):
    (tmp_path / "junk.mcap").write_bytes(b"junk")
    with pytest.raises(RecordingError, match="junk.mcap"):
        recover(tmp_path / "junk.mcap", tmp_path / "out" / "fixed.mcap")
    assert list((tmp_path / "out").iterdir()) == []
    # a failure half way through the rewrite (the temp file already holds records)
    with Recorder(tmp_path / "r.mcap", chunk_size=1024) as rec:
        rec.write(make_episodes(2, 20))
    from tactrl.record import _repair

    real_scan = _repair.scan

    def failing_scan(path, report):
        for i, item in enumerate(real_scan(path, report)):
            if i == 50:
                raise OSError("disk gone")
            yield item

    monkeypatch.setattr(_repair, "scan", failing_scan)
    with pytest.raises(OSError, match="disk gone"):
        recover(tmp_path / "r.mcap", tmp_path / "out" / "fixed.mcap")
    assert list((tmp_path / "out").iterdir()) == []


@pytest.mark.slow
def test_recorder_benchmark_runs_and_prints_json_lines():
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / "bench" / "recorder.py"), "--episodes", "1",
                           "--steps", "20", "--repeats", "1"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = [json.loads(line) for line in proc.stdout.splitlines()]
    assert {r["figure"] for r in rows} == {"recorder_payload_throughput", "bare_writer_throughput",
                                          "collection_throughput_recorder_on"}
    assert all(r["value"] > 0 and r["reference"] > 0 for r in rows)


def test_when_json_output_is_piped_into_head_expect_no_broken_pipe_traceback(tmp_path):
    for i in range(8):
        with Recorder(tmp_path / f"r{i}.mcap") as rec:
            rec.write(make_episodes(1, 3))
    proc = subprocess.run(f"{sys.executable} {ROOT / 'tools' / 'mcap_info.py'} --json {tmp_path} | head -c 10",
                          shell=True, capture_output=True, text=True, timeout=120)
    assert "BrokenPipeError" not in proc.stderr and "Traceback" not in proc.stderr, proc.stderr


def test_a_recovered_file_reads_as_its_damaged_source(tmp_path):
    # cuts and flipped bytes across the whole file: what recover writes must read back exactly as the source
    # reads (a channel with no readable message kept, channels defined in a bad chunk taken from the summary)
    import warnings

    import torch

    from tactrl.record import iter_episodes

    def read(path):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return [(e.episode, e.piece, {k: e.td[k] for k in e.td.keys(True, True)}) for e in iter_episodes(path)]

    src = tmp_path / "src.mcap"
    with Recorder(src, chunk_size=512) as rec:
        rec.write(make_episodes(2, 20, seed=3))
    raw, checked = src.read_bytes(), 0
    for offset in range(0, len(raw), len(raw) // 40):
        for damaged in (raw[:offset], raw[:offset] + bytes([raw[offset] ^ 0x10]) + raw[offset + 1:]):
            (tmp_path / "in.mcap").write_bytes(damaged)
            try:
                want = read(tmp_path / "in.mcap")
            except RecordingError:
                continue
            recover(tmp_path / "in.mcap", tmp_path / "out.mcap")
            got = read(tmp_path / "out.mcap")
            assert [g[:2] for g in got] == [w[:2] for w in want], offset
            for (_, _, g), (_, _, w) in zip(got, want):
                assert g.keys() == w.keys(), offset
                assert all(torch.equal(g[k], w[k]) or (g[k].isnan() == w[k].isnan()).all() for k in g), offset
            checked += 1
    assert checked > 40
