"""A writer killed mid-stream: SIGKILL loses at most the open chunk, SIGTERM leaves a finished file."""

from __future__ import annotations

import importlib.util
import os
import random
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest
import torch
from mcap.records import Message

from tactrl.record import RecordingLossWarning, inspect_recording, iter_episodes, recover
from tactrl.record._reader import ScanReport, scan

from . import _writer_child as child
from .conftest import assert_bit_exact

CHILD = Path(__file__).with_name("_writer_child.py")
ROOT = Path(__file__).resolve().parents[2]


def _run_and_signal(tmp_path: Path, sig: int, delay_s: float, signals: bool) -> tuple[Path, tuple[int, int, int], int]:
    out, status = tmp_path / "killed.mcap", tmp_path / "status"
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.Popen([sys.executable, str(CHILD), str(out), str(status)] + (["signals"] if signals else []),
                            env=env, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while not (status.exists() and status.read_text().strip()):  # wait until it is writing
        assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
        assert time.monotonic() < deadline, "child never started writing"
        time.sleep(0.02)
    time.sleep(delay_s)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)  # reads and closes the stderr pipe (no unclosed-file warning)
    rc = proc.returncode
    assert rc is not None, err.decode()[-2000:]
    steps, messages, durable = map(int, status.read_text().split())
    return out, (steps, messages, durable), rc


def _check_prefix(path: Path) -> int:
    """Every recovered episode equals the child's deterministic data; returns transitions recovered."""
    total = 0
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for ep in iter_episodes(path):
            want = torch.stack([child.step_td(ep.episode, k) for k in range(ep.length)])
            assert_bit_exact(ep.td, want)
            total += ep.length
    return total, caught


@pytest.mark.parametrize("seed", [0, 1, *(pytest.param(s, marks=pytest.mark.slow) for s in range(2, 8))])
def test_sigkill_at_a_random_moment_loses_at_most_the_open_chunk(tmp_path, seed, capsys):
    delay = random.Random(seed).uniform(0.2, 1.5)
    out, (steps, messages, durable), rc = _run_and_signal(tmp_path, signal.SIGKILL, delay, signals=True)
    assert rc == -signal.SIGKILL
    report = ScanReport(out)
    recovered = sum(isinstance(rec, Message) for rec, _ in scan(out, report))
    assert not report.complete
    # everything in a closed chunk when the child last reported is back ...
    assert recovered >= durable, (recovered, durable)
    # ... and at most one chunk's worth (plus the write in flight) is missing: a message record in a
    # chunk is >= 31 bytes (9 header + 22 fixed fields) + its payload (>= 8 bytes here)
    per_write = 1 + 1 + 1 + 1 + 1 + 1 + 1 + 2  # 4 state, action, reward, + episode begin/end markers
    print(f"SIGKILL after {delay:.2f} s: {messages} messages written (last report), {recovered} recovered, "
          f"{max(messages - recovered, 0)} lost")
    assert messages + per_write - recovered <= 64 * 1024 // (31 + 8) + per_write
    transitions, caught = _check_prefix(out)
    assert transitions >= (durable // 7) - 2 * child.EPISODE_STEPS
    lost = [str(w.message) for w in caught if issubclass(w.category, RecordingLossWarning)]
    assert any("not finished" in m and ("bytes after it" in m or "ends on a record boundary" in m)
               for m in lost), lost  # it says what it lost (a cut between two records loses no byte of the file)
    # mcap_info says what McapDataset lost, in steps and seconds (and what the open chunk may have held)
    info = inspect_recording(out)
    lost = info["lost"]
    assert info["status"] == "recoverable" and lost["step_s"] == pytest.approx(0.2)
    assert lost["steps_readable"] == transitions
    # ``steps`` is the child's last report, written after each write: the write in flight when the kill came can
    # already be on disk (a flush_s flush) without being reported, so at most one transition more is readable
    assert transitions <= steps + 1
    assert steps <= transitions + lost["steps"] + lost["open_chunk_steps_max"] + 1
    assert lost["open_chunk_seconds_max"] == pytest.approx(lost["open_chunk_steps_max"] * 0.2)
    spec = importlib.util.spec_from_file_location("mcap_info", ROOT / "tools" / "mcap_info.py")
    mcap_info = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mcap_info)
    mcap_info.print_info(info)
    text = capsys.readouterr().out
    assert f"McapDataset reads {transitions} steps" in text and "s) were in the chunk open" in text
    assert "mid-record" not in text and "the 0 bytes" not in text
    # recover rewrites it whole: a finished file with the same messages
    rep = recover(out, tmp_path / "fixed.mcap")
    assert rep.messages == recovered and not rep.source_complete and rep.bytes_lost == report.lost_bytes
    info = inspect_recording(tmp_path / "fixed.mcap")
    assert info["status"] == "complete"
    assert info["messages"] == recovered
    assert _check_prefix(tmp_path / "fixed.mcap")[0] == transitions


def test_sigterm_closes_the_file_with_its_summary(tmp_path):
    out, (steps, messages, durable), rc = _run_and_signal(tmp_path, signal.SIGTERM, 0.5, signals=True)
    assert rc == -signal.SIGTERM  # the default action still runs, after the file is closed
    info = inspect_recording(out)
    assert info["status"] == "complete" and info["bytes_lost"] == 0
    assert info["messages"] >= messages  # nothing written before the signal is missing
    with warnings.catch_warnings():
        warnings.simplefilter("error", RecordingLossWarning)  # a finished file: no loss to report
        eps = list(iter_episodes(out))
    assert sum(e.length for e in eps) >= steps
    assert eps[-1].reason in ("signal", "done")
    for ep in eps[-2:]:
        want = torch.stack([child.step_td(ep.episode, k) for k in range(ep.length)])
        assert_bit_exact(ep.td, want)


def test_sigint_in_the_parent_closes_the_file_and_raises_keyboard_interrupt(tmp_path):
    from tactrl.record import Recorder

    before = signal.getsignal(signal.SIGINT)  # not necessarily default_int_handler (an earlier test's recorder)
    rec = Recorder(tmp_path / "r.mcap")
    rec.write(child.step_td(0, 0))
    with pytest.raises(KeyboardInterrupt):
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(1)
    assert rec.closed
    assert inspect_recording(tmp_path / "r.mcap")["status"] == "complete"
    assert signal.getsignal(signal.SIGINT) is before  # handler restored
