"""SIGINT/SIGTERM stop every open hardware env's robot first, then the signal goes on to the handler that was
there before (the recorder's guard closes its recordings, then the signal acts as it would have).

Installed on top of whatever handler is current when the first env registers (from the main thread):
recipes open their recorder before the Collector builds its env, so the order is stop -> recorder closed.

The handler before ours is kept for as long as ours is in the chain, so it is always called (or put back):

- the last env closes with ours on top: the previous handler is put back;
- the last env closes with another handler stacked on ours since (a recorder opened after the env, which
  saved ours and calls it): ours stays in that chain as a pass-through to the previous handler (with no env
  open it stops nothing), and is not installed a second time when the next env opens; the stacked handler
  puts ours back when it goes, and the next env closing with ours on top restores the previous one.
"""

from __future__ import annotations

import logging
import signal
import threading
import weakref
from typing import Any

from .._signals import install, pass_on, restore

log = logging.getLogger(__name__)
_ENVS: "weakref.WeakSet[Any]" = weakref.WeakSet()
_SAVED: dict[int, Any] = {}  # signum -> the handler before ours, while ours is in the chain
_LOCK = threading.Lock()


def _on_signal(signum: int, frame) -> None:
    name = signal.Signals(signum).name
    for env in list(_ENVS):
        try:
            env.emergency_stop(f"{name} received")
        except Exception:  # stopping the others (and passing the signal on) matters more
            log.exception("stopping the robot on %s failed", name)
    pass_on(signum, frame, _SAVED.get(signum, signal.SIG_DFL), _SAVED)


def register(env: Any) -> None:
    with _LOCK:
        _ENVS.add(env)
        install(_on_signal, _SAVED)  # main thread only: a worker thread's env relies on the watchdog


def unregister(env: Any) -> None:
    with _LOCK:
        _ENVS.discard(env)
        if not len(_ENVS):
            restore(_on_signal, _SAVED)
