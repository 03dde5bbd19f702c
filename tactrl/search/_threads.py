"""One BLAS thread for the search room's small linear algebra.

MORE's matrices are D × D and n × n with D, n at most a few hundred. On such sizes a multithreaded
BLAS gains nothing and, on a loaded 2-core machine, its spinning worker threads turn a 5 ms update
into 80 ms (measured: ``tools/bench/policy_search.py``). threadpoolctl limits the BLAS of numpy and
scipy (they may load different OpenBLAS builds) for the duration of a call only.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import TypeVar

from threadpoolctl import ThreadpoolController

F = TypeVar("F", bound=Callable)
_CONTROLLER: ThreadpoolController | None = None


def _controller() -> ThreadpoolController:
    """Created at first use, not at import: a controller sees only the BLAS libraries loaded when it is
    made, and scipy's own OpenBLAS (used by L-BFGS-B) loads after numpy's."""
    global _CONTROLLER
    if _CONTROLLER is None:
        import scipy.linalg  # noqa: F401  (load scipy's BLAS before looking)
        import scipy.optimize  # noqa: F401

        _CONTROLLER = ThreadpoolController()
    return _CONTROLLER


def single_blas_thread(fn: F) -> F:
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with _controller().limit(limits=1, user_api="blas"):
            return fn(*args, **kwargs)

    return wrapper  # type: ignore[return-value]
