"""SIGINT/SIGTERM stop every open hardware env's robot first, then the signal goes on to the handler that was
there before (the recorder's guard closes its recordings, then the signal acts as it would have).

Installed on top of whatever handler is current when the first env registers (from the main thread):
recipes open their recorder before the Collector builds its env, so the order is stop -> recorder closed.
"""

from __future__ import annotations

import logging
import os
import signal
import threading
import weakref
from typing import Any

log = logging.getLogger(__name__)
SIGNALS = (signal.SIGINT, signal.SIGTERM)
_ENVS: "weakref.WeakSet[Any]" = weakref.WeakSet()
_SAVED: dict[int, Any] = {}
_LOCK = threading.Lock()


def _on_signal(signum: int, frame) -> None:
    name = signal.Signals(signum).name
    for env in list(_ENVS):
        try:
            env.emergency_stop(f"{name} received")
        except Exception:  # stopping the others (and passing the signal on) matters more
            log.exception("stopping the robot on %s failed", name)
    prev = _SAVED.get(signum, signal.SIG_DFL)
    if callable(prev):
        prev(signum, frame)
    elif prev == signal.SIG_DFL:
        signal.signal(signum, signal.SIG_DFL)
        _SAVED.pop(signum, None)
        os.kill(os.getpid(), signum)


def register(env: Any) -> None:
    with _LOCK:
        _ENVS.add(env)
        if threading.current_thread() is not threading.main_thread():
            return  # only the main thread may install handlers (a worker thread's env relies on the watchdog)
        for sig in SIGNALS:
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
            if signal.getsignal(sig) is _on_signal:
                signal.signal(sig, prev)
            del _SAVED[sig]
