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

from .._signals import pass_on

log = logging.getLogger(__name__)
SIGNALS = (signal.SIGINT, signal.SIGTERM)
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
        if threading.current_thread() is not threading.main_thread():
            return  # only the main thread may install handlers (a worker thread's env relies on the watchdog)
        for sig in SIGNALS:
            if sig in _SAVED:
                continue  # ours is in the chain already (on top, or under a handler that calls it)
            cur = signal.getsignal(sig)
            if cur is _on_signal or cur is signal.SIG_IGN or cur is None:
                continue
            _SAVED[sig] = cur
            signal.signal(sig, _on_signal)


def unregister(env: Any) -> None:
    with _LOCK:
        _ENVS.discard(env)
        if len(_ENVS) or threading.current_thread() is not threading.main_thread():
            return
        for sig, prev in list(_SAVED.items()):
            if signal.getsignal(sig) is _on_signal:  # on top: put the one before back
                signal.signal(sig, prev)
                del _SAVED[sig]
            # else a handler stacked on ours calls ours: keep ``prev`` so ours passes the signal on to it
