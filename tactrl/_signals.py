"""SIGINT/SIGTERM handler chaining, shared by the record and hardware rooms' handlers; each room keeps its own
``saved`` map (signum -> the handler below ours, for as long as ours is in the chain)."""

from __future__ import annotations

import os
import signal
import threading
from typing import Any

SIGNALS = (signal.SIGINT, signal.SIGTERM)


def install(handler: Any, saved: dict[int, Any]) -> None:
    """Put ``handler`` on top of SIGINT/SIGTERM, saving the one there, unless it is in the chain already (on
    top, or under a handler stacked on it that calls it) or the signal is ignored. Main thread only."""
    if threading.current_thread() is not threading.main_thread():
        return
    for sig in SIGNALS:
        cur = signal.getsignal(sig)
        if sig not in saved and cur is not handler and cur is not signal.SIG_IGN and cur is not None:
            saved[sig] = cur
            signal.signal(sig, handler)


def restore(handler: Any, saved: dict[int, Any]) -> None:
    """Put the saved handlers back where ``handler`` is on top. Where another handler was stacked on it since
    (and calls it), ``handler`` stays in that chain, passing signals on to the saved one. Main thread only."""
    if threading.current_thread() is not threading.main_thread():
        return
    for sig, prev in list(saved.items()):
        if signal.getsignal(sig) is handler:
            signal.signal(sig, prev)
            del saved[sig]


def pass_on(signum: int, frame, prev: Any, saved: dict[int, Any]) -> None:
    """Act as ``prev``, the handler before ours, would have: call it, or take the default action (put
    ``SIG_DFL`` back, forget ``saved[signum]`` and re-deliver the signal); ``SIG_IGN`` / ``None``: nothing."""
    if callable(prev):
        prev(signum, frame)
    elif prev == signal.SIG_DFL:
        signal.signal(signum, signal.SIG_DFL)
        saved.pop(signum, None)
        os.kill(os.getpid(), signum)
