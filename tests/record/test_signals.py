"""The recorders' one signal guard: a SIGINT/SIGTERM closes every open recorder (at once, or as soon as
a write in flight on any thread finishes, even one that raises), then acts exactly once as before."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
import warnings
from pathlib import Path

import pytest
import torch

from tactrl.record import Recorder, RecordingLossWarning, inspect_recording, iter_episodes
from tactrl.record._recorder import _on_signal

from . import _writer_child as child

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]

pytestmark = pytest.mark.skipif(threading.current_thread() is not threading.main_thread(),
                                reason="signal handlers need the main thread")


def _seq(e: int, k0: int, n: int):
    return torch.stack([child.step_td(e, k) for k in range(k0, k0 + n)])


@pytest.fixture
def handlers():
    """The SIGINT/SIGTERM handlers before the test (an earlier test's open recorder may have put ours)."""
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    yield saved
    for s, h in saved.items():
        if signal.getsignal(s) is not h:
            signal.signal(s, h)


def _run_child(tmp_path: Path, source: str, *args: object, timeout: float = 60) -> subprocess.CompletedProcess:
    """Run a child script (``source``, ``{here}`` filled in) in a fresh interpreter with this checkout on its path."""
    script = tmp_path / "child.py"
    script.write_text(source.format(here=str(HERE)))
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.run([sys.executable, str(script), *map(str, args)], env=env, capture_output=True, text=True,
                          timeout=timeout)


def _complete(path: Path) -> list:
    assert inspect_recording(path)["status"] == "complete"
    with warnings.catch_warnings():
        warnings.simplefilter("error", RecordingLossWarning)  # a finished file: no loss to report
        return list(iter_episodes(path))


_THREAD_CHILD = textwrap.dedent("""
    import os, signal, sys, threading, time
    sys.path.insert(0, {here!r})
    import torch
    from _writer_child import step_td
    from tactrl.record import Recorder, RecorderClosedError

    out, status = sys.argv[1], sys.argv[2]
    rec = Recorder(out, chunk_size=4096)
    write_row, calls = rec._write_row, [0]

    def hooked(*a, **k):  # the 3rd write, mid-write, on the worker thread: SIGTERM
        calls[0] += 1
        if calls[0] == 3:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.5)  # the main thread's handler runs meanwhile; it must not close us mid-write
            with open(status, "w") as f:
                f.write(f"{{rec.closed}} {{rec._pending_close}} {{threading.current_thread().name}}")
        return write_row(*a, **k)

    rec._write_row = hooked

    def work():
        try:
            for j in range(1000):
                rec.write(torch.stack([step_td(0, k) for k in range(5 * j, 5 * j + 5)]))
        except RecorderClosedError:
            pass

    t = threading.Thread(target=work, name="worker")
    t.start()
    while t.is_alive():
        t.join(0.05)
    sys.exit(3)  # the signal did not act
""")


def test_sigterm_during_a_worker_thread_write_closes_the_file_then_kills_the_process(tmp_path):
    out, status = tmp_path / "w.mcap", tmp_path / "status"
    proc = _run_child(tmp_path, _THREAD_CHILD, out, status, timeout=120)
    assert proc.returncode == -signal.SIGTERM, (proc.returncode, proc.stderr[-3000:])
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    assert status.read_text().split() == ["False", "signal", "worker"]  # deferred, not closed mid-write
    eps = _complete(out)
    assert sum(e.length for e in eps) == 15  # all three writes, the one in flight included
    assert eps[-1].reason == "signal"


def test_non_lifo_close_restores_the_handlers_and_sigint_raises(tmp_path, handlers):
    a = Recorder(tmp_path / "a.mcap")
    b = Recorder(tmp_path / "b.mcap")
    assert signal.getsignal(signal.SIGINT) is _on_signal and signal.getsignal(signal.SIGTERM) is _on_signal
    a.close()
    b.close()
    assert signal.getsignal(signal.SIGINT) is handlers[signal.SIGINT]
    assert signal.getsignal(signal.SIGTERM) is handlers[signal.SIGTERM]
    with pytest.raises(KeyboardInterrupt):
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(1)


def test_sigint_closes_every_open_recorder_then_raises_once(tmp_path, handlers):
    recs = [Recorder(tmp_path / f"{i}.mcap") for i in range(3)]
    for i, r in enumerate(recs):
        r.write(_seq(i, 0, 3))
    with pytest.raises(KeyboardInterrupt):
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(1)
    assert all(r.closed for r in recs)
    for i in range(3):
        assert [e.reason for e in _complete(tmp_path / f"{i}.mcap")] == ["signal"]
    assert signal.getsignal(signal.SIGINT) is handlers[signal.SIGINT]


def test_a_signal_during_a_write_that_raises_still_closes_and_acts(tmp_path, handlers):
    rec = Recorder(tmp_path / "r.mcap")
    rec.write(_seq(0, 0, 4))
    seen = []

    def boom(*a, **k):
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.05)  # the handler has run: the write holds the lock, so it only marked us
        seen.append((rec.closed, rec._pending_close))
        raise RuntimeError("boom")

    rec._write_row = boom
    with pytest.raises(KeyboardInterrupt) as ei:
        rec.write(_seq(0, 4, 4))
    assert seen == [(False, "signal")]
    assert isinstance(ei.value.__context__, RuntimeError)  # the write's own error is kept as the context
    assert rec.closed
    assert sum(e.length for e in _complete(tmp_path / "r.mcap")) == 4
    assert signal.getsignal(signal.SIGINT) is handlers[signal.SIGINT]


def test_a_signal_while_registering_channels_waits_for_the_write(tmp_path, handlers):
    rec = Recorder(tmp_path / "r.mcap")
    channel = rec._channel
    seen = []

    def first_channel(*a, **k):  # the very first thing write does with the writer
        if not seen:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
            seen.append(rec.closed)
        return channel(*a, **k)

    rec._channel = first_channel
    with pytest.raises(KeyboardInterrupt):
        rec.write(_seq(0, 0, 6))
    assert seen == [False] and rec.closed
    eps = _complete(tmp_path / "r.mcap")
    assert sum(e.length for e in eps) == 6 and eps[-1].reason == "signal"


def test_sigint_during_a_worker_thread_write_raises_in_the_main_thread(tmp_path, handlers):
    rec = Recorder(tmp_path / "r.mcap")
    write_row = rec._write_row
    seen = []

    def slow(*a, **k):
        if not seen:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.3)
            seen.append(rec.closed)
        return write_row(*a, **k)

    rec._write_row = slow
    t = threading.Thread(target=rec.write, args=(_seq(0, 0, 5),))
    with pytest.raises(KeyboardInterrupt):
        t.start()
        while t.is_alive():
            t.join(0.05)
        time.sleep(1)
    t.join()
    assert seen == [False] and rec.closed
    assert sum(e.length for e in _complete(tmp_path / "r.mcap")) == 5
    Recorder(tmp_path / "s.mcap").close()  # closed on the worker, the guard stayed; a main-thread close restores
    assert signal.getsignal(signal.SIGINT) is handlers[signal.SIGINT]


def test_closed_on_a_worker_thread_the_guard_stays_and_passes_signals_on(tmp_path, handlers):
    rec = Recorder(tmp_path / "r.mcap")
    t = threading.Thread(target=rec.close)
    t.start()
    t.join()
    assert rec.closed
    assert signal.getsignal(signal.SIGINT) is _on_signal  # only the main thread may restore it
    with pytest.raises(KeyboardInterrupt):  # with nothing open it just passes the signal on
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(1)
    Recorder(tmp_path / "s.mcap").close()  # the next main-thread close puts the saved handlers back
    assert signal.getsignal(signal.SIGINT) is handlers[signal.SIGINT]
    assert signal.getsignal(signal.SIGTERM) is handlers[signal.SIGTERM]


def test_handle_signals_false_installs_nothing(tmp_path, handlers):
    with Recorder(tmp_path / "r.mcap", handle_signals=False) as rec:
        assert signal.getsignal(signal.SIGINT) is handlers[signal.SIGINT]
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1)
        assert not rec.closed


_HANDOVER_CHILD = textwrap.dedent("""
    import signal, sys, threading
    sys.path.insert(0, {here!r})
    import torch
    from _writer_child import step_td
    from tactrl.record import Recorder

    out, side = sys.argv[1], sys.argv[2]
    rec = Recorder(out)

    class Lock:  # the recorder's lock, with a SIGINT handled while it changes hands (the lock held, no owner)
        def __init__(self):
            self.real, self.armed = threading.RLock(), False

        def acquire(self, *a):
            got = self.real.acquire(*a)
            self.fire("acquire")
            return got

        def release(self):
            self.fire("release")
            self.real.release()

        def _is_owned(self):
            return self.real._is_owned()

        def fire(self, where):
            if self.armed and where == side:
                self.armed = False
                signal.raise_signal(signal.SIGINT)
                (lambda: None)()  # a Python call: the handler runs here, inside the handover

    rec._lock = Lock()
    for j in range(3):
        rec._lock.armed = j == 2
        try:
            rec.write(torch.stack([step_td(0, k) for k in range(4 * j, 4 * j + 4)]))
        except KeyboardInterrupt:
            print("interrupted", j, rec.closed)
""")


@pytest.mark.parametrize("side", ["acquire", "release"])
def test_a_signal_while_the_lock_changes_hands_closes_the_file_without_a_deadlock(tmp_path, side):
    # the handler ran with the lock held and no owner named yet (or any more): close() waited on the lock forever
    out = tmp_path / "w.mcap"
    try:
        proc = _run_child(tmp_path, _HANDOVER_CHILD, out, side, timeout=30)
    except subprocess.TimeoutExpired:
        pytest.fail(f"a SIGINT handled as the recorder's lock was {side}d deadlocked the process")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.split() == ["interrupted", "2", "True"], (proc.stdout, proc.stderr[-3000:])
    eps = _complete(out)
    assert sum(e.length for e in eps) == 12 and eps[-1].reason == "signal"  # the interrupted write kept


_WAITING_CHILD = textwrap.dedent("""
    import signal, sys, threading, time
    sys.path.insert(0, {here!r})
    import torch
    from _writer_child import step_td
    from tactrl.record import Recorder

    out, case = sys.argv[1], sys.argv[2]
    if case == "raising_handler":  # a handler of the user's that raises while the main thread waits for the lock
        def on_alarm(s, f):
            raise TimeoutError("alarm")
        signal.signal(signal.SIGALRM, on_alarm)
    rec = Recorder(out, flush_s=None)
    write_row, busy = rec._write_row, threading.Event()

    def slow(*a, **k):  # the worker holds the recorder's lock for a second
        if threading.current_thread() is not threading.main_thread():
            busy.set()
            time.sleep(1.0)
        return write_row(*a, **k)

    rec._write_row = slow
    seq = lambda k0: torch.stack([step_td(0, k) for k in range(k0, k0 + 4)])
    worker = []

    def work():
        try:
            rec.write(seq(0))
            worker.append("ok")
        except BaseException as err:
            worker.append(type(err).__name__)

    t = threading.Thread(target=work)
    t.start()
    busy.wait()
    main = threading.main_thread().ident
    sig = signal.SIGALRM if case == "raising_handler" else signal.SIGINT
    threading.Thread(target=lambda: (time.sleep(0.3), signal.pthread_kill(main, sig)), daemon=True).start()
    try:
        rec.write(seq(4))  # waits for the worker's write; the signal comes meanwhile
        print("main:returned", end=" ")
    except BaseException as err:
        print(f"main:{{type(err).__name__}}", end=" ")
    t.join()
    print(f"worker:{{worker[0]}}", end=" ")
    if case == "raising_handler":  # the recorder still works, and a later SIGINT still closes it
        rec.write(seq(4))
        try:
            signal.raise_signal(signal.SIGINT)
            time.sleep(0.5)
        except KeyboardInterrupt:
            print("later_sigint:KeyboardInterrupt", end=" ")
    print(f"closed:{{rec.closed}}")
""")


@pytest.mark.parametrize("case, expected", [
    # our handler waits for the worker's write, closes the file, then the signal acts on the main thread
    ("sigint", "main:KeyboardInterrupt worker:ok closed:True"),
    # another handler's exception leaves the waiting main thread a normal user of the recorder
    ("raising_handler", "main:TimeoutError worker:ok later_sigint:KeyboardInterrupt closed:True"),
])
def test_a_signal_while_the_main_thread_waits_for_a_workers_write(tmp_path, case, expected):
    out = tmp_path / "w.mcap"
    proc = _run_child(tmp_path, _WAITING_CHILD, out, case)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.split() == expected.split(), (proc.stdout, proc.stderr[-3000:])
    eps = _complete(out)
    # the worker's 4 steps; the interrupted write never wrote; raising_handler: the later write's 4 too
    assert sum(e.length for e in eps) == (4 if case == "sigint" else 8) and eps[-1].reason == "signal"


_SIGTERM_CHILD = textwrap.dedent("""
    import signal, sys, threading, time
    sys.path.insert(0, {here!r})
    import torch
    from _writer_child import step_td
    from tactrl.record import Recorder

    out, case = sys.argv[1], sys.argv[2]
    seq = lambda k0: torch.stack([step_td(0, k) for k in range(k0, k0 + 4)])
    rec = Recorder(out, flush_s=None)
    rec.write(seq(0))
    if case == "close_on_a_worker":  # a worker is writing the summary (slowly) when SIGTERM comes
        sink_close, closing = rec._sink.close, threading.Event()

        def slow_close():
            closing.set()
            time.sleep(1.0)
            sink_close()

        rec._sink.close = slow_close
        threading.Thread(target=rec.close).start()
        closing.wait()
        signal.raise_signal(signal.SIGTERM)
        time.sleep(2)
    else:  # SIGTERM, then SIGINT, both during the main thread's own write: both deferred, SIGTERM acts
        write_row = rec._write_row

        def twice(*a, **k):
            signal.raise_signal(signal.SIGTERM)
            (lambda: None)()
            signal.raise_signal(signal.SIGINT)
            (lambda: None)()
            return write_row(*a, **k)

        rec._write_row = twice
        try:
            rec.write(seq(4))
        except KeyboardInterrupt:
            pass
        time.sleep(2)
    sys.exit(3)  # SIGTERM did not act
""")


@pytest.mark.parametrize("case, steps", [("close_on_a_worker", 4), ("a_sigint_after_a_deferred_sigterm", 8)])
def test_sigterm_kills_the_process_only_once_the_file_is_complete(tmp_path, case, steps):
    # close_on_a_worker: the handler took the closing recorder for closed and killed the process mid-summary;
    # the second case: the later SIGINT replaced the deferred SIGTERM (KeyboardInterrupt caught, exit 3)
    out = tmp_path / "w.mcap"
    proc = _run_child(tmp_path, _SIGTERM_CHILD, out, case)
    assert proc.returncode == -signal.SIGTERM, (proc.returncode, proc.stderr[-3000:])
    assert sum(e.length for e in _complete(out)) == steps


_QUEUE_CHILD = textwrap.dedent("""
    import signal, sys, threading
    sys.path.insert(0, {here!r})
    import torch
    from _writer_child import step_td
    from tactrl.record import Recorder

    out, case = sys.argv[1], sys.argv[2]
    seq = lambda k0: torch.stack([step_td(0, k) for k in range(k0, k0 + 4)])
    calls = []

    def before(signum, frame):  # the handler below ours: counts what reaches it
        calls.append(signal.Signals(signum).name)
        raise KeyboardInterrupt

    if case == "nested":
        signal.signal(signal.SIGINT, before)
    rec1, rec2 = Recorder(out + ".1.mcap", flush_s=None), Recorder(out + ".2.mcap", flush_s=None)

    fired = []

    def fire(sig):
        fired.append(sig)
        signal.raise_signal(sig)
        (lambda: None)()  # a Python call: the handler runs here

    if case == "sigterm_after_a_deferred_sigint":  # SIGTERM lands after the write's release, before its close
        class Lock:
            def __init__(self):
                self.real, self.armed = threading.RLock(), True

            def acquire(self, *a):
                return self.real.acquire(*a)

            def _is_owned(self):
                return self.real._is_owned()

            def release(self):
                self.real.release()
                if self.armed and fired:  # the write's own release, after the SIGINT it deferred
                    self.armed = False
                    fire(signal.SIGTERM)

        rec1._lock = Lock()
        write_row = rec1._write_row
        rec1._write_row = lambda *a, **k: (fire(signal.SIGINT), write_row(*a, **k))[1]
    else:  # rec1's write writes rec2 (both held by the main thread) when SIGINT comes
        row1, row2 = rec1._write_row, rec2._write_row
        rec1._write_row = lambda *a, **k: (rec2.write(seq(100)), row1(*a, **k))[1]
        rec2._write_row = lambda *a, **k: (fire(signal.SIGINT), row2(*a, **k))[1]
    try:
        rec1.write(seq(0))
    except KeyboardInterrupt:
        print("KeyboardInterrupt", *calls, rec1.closed, rec2.closed)
""")


@pytest.mark.parametrize("case, rc, stdout", [
    ("sigterm_after_a_deferred_sigint", -signal.SIGTERM, ""),  # the SIGINT's KeyboardInterrupt masked the SIGTERM
    ("nested", 0, "KeyboardInterrupt SIGINT True True"),       # passed on once per recorder held: twice
])
def test_each_signal_acts_once_after_every_file_is_closed(tmp_path, case, rc, stdout):
    proc = _run_child(tmp_path, _QUEUE_CHILD, tmp_path / "w", case)
    assert (proc.returncode, proc.stdout.strip()) == (rc, stdout), proc.stderr[-3000:]
    for i in (1, 2):
        _complete(tmp_path / f"w.{i}.mcap")


_RESTORE_CHILD = textwrap.dedent("""
    import os, signal, sys
    sys.path.insert(0, {here!r})
    import torch
    from _writer_child import step_td
    from tactrl.record import Recorder
    from tactrl.record import _recorder

    out = sys.argv[1]
    seq = lambda: torch.stack([step_td(0, k) for k in range(4)])
    rec = Recorder(out + ".1.mcap", flush_s=None)
    restore, write_row, second = _recorder.restore, rec._write_row, []

    def restore_then_a_second_sigint(*a):  # a second Ctrl-C right after the handlers before ours are back
        restore(*a)
        if not second:
            second.append(1)
            os.kill(os.getpid(), signal.SIGINT)
            (lambda: None)()

    _recorder.restore = restore_then_a_second_sigint
    rec._write_row = lambda *a, **k: (os.kill(os.getpid(), signal.SIGINT), (lambda: None)(), write_row(*a, **k))[2]
    try:
        rec.write(seq())
    except KeyboardInterrupt:
        print("KeyboardInterrupt", end=" ")
    _recorder.restore = restore
    print(len(_recorder._DEFERRED), end=" ")  # nothing left to act later, on another recorder's call
    with Recorder(out + ".2.mcap", flush_s=None) as rec2:
        rec2.write(seq())
    print("later_recorder_ok")
""")


def test_a_second_sigint_as_the_handlers_are_put_back_leaves_no_signal_behind(tmp_path):
    # the first SIGINT stayed queued and raised KeyboardInterrupt later inside an unrelated recorder's write
    proc = _run_child(tmp_path, _RESTORE_CHILD, tmp_path / "w")
    assert (proc.returncode, proc.stdout.split()) == (0, ["KeyboardInterrupt", "0", "later_recorder_ok"]), \
        proc.stderr[-3000:]
    assert [e.reason for e in _complete(tmp_path / "w.1.mcap")] == ["signal"]
    _complete(tmp_path / "w.2.mcap")
