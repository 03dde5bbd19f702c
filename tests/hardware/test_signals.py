"""The hardware envs' SIGINT/SIGTERM handler chains the handler before it (the MCAP recorder's guard, or the
process's own) in every order in which envs and recorders open and close: the robot is stopped, the recording
closed, the previous handler called exactly once, and put back when the last of them goes."""

from __future__ import annotations

import os
import signal
import threading

import pytest

from tactrl.hardware import HardwareEnv
from tactrl.hardware import _signals
from tactrl.record import Recorder

from .conftest import FAST_CABLE, FakeGelSight, FakeRobot

pytestmark = pytest.mark.skipif(threading.current_thread() is not threading.main_thread(),
                                reason="signal handlers need the main thread")

SIG = signal.SIGTERM


@pytest.fixture
def chain(monkeypatch):
    """A sentinel as the process's SIGTERM handler (records its calls); os.kill recorded, not sent (a handler
    that wrongly fell back to the default action would otherwise kill the test run)."""
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    calls: list[str] = []
    kills: list[int] = []

    def original(signum, frame):
        calls.append("original")

    signal.signal(SIG, original)
    monkeypatch.setattr(os, "kill", lambda pid, signum: kills.append(signum))
    yield original, calls, kills
    for s, h in saved.items():
        signal.signal(s, h)
    _signals._SAVED.clear()


def make_env(events: list[str] | None = None) -> tuple[HardwareEnv, FakeRobot]:
    robot = FakeRobot()
    if events is not None:
        stop = robot.stop

        def logged_stop():
            events.append("robot stopped")
            stop()

        robot.stop = logged_stop
    return HardwareEnv("cable", robot, [FakeGelSight()], world=FAST_CABLE, seed=0), robot


def fire() -> None:
    """Deliver SIGTERM to the handler installed now, as the interpreter would."""
    signal.getsignal(SIG)(SIG, None)


def test_when_a_recorder_guard_is_below_the_env_expect_robot_stopped_then_recording_closed_then_previous_called(
        chain, tmp_path):
    original, calls, kills = chain
    events: list[str] = []
    rec = Recorder(tmp_path / "r.mcap")  # opened first, as the recipes do: the env's handler goes on top
    env, robot = make_env(events)
    close = rec.close

    def logged_close(*a, **k):
        events.append("recording closed")
        return close(*a, **k)

    rec.close = logged_close
    fire()
    assert events[:2] == ["robot stopped", "recording closed"] and rec.closed and not env.active
    assert calls == ["original"] and kills == []
    env.close(raise_if_closed=False)
    # the env put the recorder's guard back; closed under the env's handler, the guard kept the original and
    # passes signals on to it, until the next recorder closes with it on top and restores the original
    fire()
    assert calls == ["original"] * 2 and kills == []
    Recorder(tmp_path / "s.mcap").close()
    assert signal.getsignal(SIG) is original


def test_when_the_env_closes_before_a_recorder_opened_after_it_expect_the_previous_handler_still_chained(
        chain, tmp_path):
    original, calls, kills = chain
    env, _ = make_env()
    rec = Recorder(tmp_path / "r.mcap")  # stacked on the env's handler (saved it as the one before)
    env.close()
    fire()  # the recorder's guard -> the env's handler (no env open: a pass-through) -> the original
    assert rec.closed and calls == ["original"] and kills == []
    # the recorder put the env's handler back; it still passes signals on, and the next env to close with it
    # on top restores the original
    fire()
    assert calls == ["original"] * 2 and kills == []
    env2, _ = make_env()
    env2.close()
    assert signal.getsignal(SIG) is original


def test_when_an_env_opens_while_its_handler_is_under_a_recorder_expect_no_second_install_and_one_call_each(
        chain, tmp_path):
    original, calls, kills = chain
    env, _ = make_env()
    rec = Recorder(tmp_path / "r.mcap")
    env.close()
    env2, robot2 = make_env()  # ours is still in the chain, under the recorder's guard: not installed again
    stops = robot2.stops
    fire()  # no recursion between the two handlers: each runs once
    assert robot2.stops == stops + 1 and not env2.active and rec.closed
    assert calls == ["original"] and kills == []
    env2.close(raise_if_closed=False)
    assert signal.getsignal(SIG) is original


def test_when_the_previous_handler_is_the_default_expect_the_signal_redelivered_after_the_stop(chain):
    signal.signal(SIG, signal.SIG_DFL)
    _, calls, kills = chain
    env, robot = make_env()
    stops = robot.stops
    fire()
    assert robot.stops == stops + 1 and kills == [SIG]  # then the default action (os.kill, recorded here)
    assert signal.getsignal(SIG) == signal.SIG_DFL and calls == []
    env.close(raise_if_closed=False)
