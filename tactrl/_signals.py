"""Passing a signal on to the handler that was there before ours (shared by the record and hardware rooms'
SIGINT/SIGTERM handlers, each of which keeps its own ``saved`` map of the handlers below it)."""

from __future__ import annotations

import os
import signal
from typing import Any


def pass_on(signum: int, frame, prev: Any, saved: dict[int, Any]) -> None:
    """Act as ``prev``, the handler before ours, would have: call it, or take the default action (put
    ``SIG_DFL`` back, forget ``saved[signum]`` and re-deliver the signal); ``SIG_IGN`` / ``None``: nothing."""
    if callable(prev):
        prev(signum, frame)
    elif prev == signal.SIG_DFL:
        signal.signal(signum, signal.SIG_DFL)
        saved.pop(signum, None)
        os.kill(os.getpid(), signum)
