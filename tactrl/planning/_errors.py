"""The ``PlannerError`` family: every failure carries a ``status`` naming what went wrong."""

from __future__ import annotations

from typing import Any


class PlannerError(RuntimeError):
    """A planner (export, MPC build or solve) that cannot do what was asked.

    Attributes:
        status: short machine-readable reason (``"unsupported_model"``, ``"bad_config"``, ``"bad_file"``,
            ``"exists"``, ``"compile_failed"``, ...).
        context: further details (the offending key, type or value).
    """

    def __init__(self, message: str, *, status: str, **context: Any) -> None:
        self.status = status
        self.context = dict(context)
        self.detail = message
        self._init_kwargs: dict[str, Any] = {"status": status, **context}
        super().__init__(f"[{status}] {message}")

    def __reduce__(self):  # keep the context through pickling (multiprocessing, joblib)
        return (_rebuild, (type(self), self.detail, self._init_kwargs))


def _rebuild(cls, message: str, kwargs: dict[str, Any]) -> PlannerError:
    return cls(message, **kwargs)


class UnsupportedModelError(PlannerError, TypeError):
    """A gpytorch model or likelihood the CasADi export does not cover; ``found`` names what it found."""

    def __init__(self, message: str, *, found: str, **context: Any) -> None:
        super().__init__(message, status="unsupported_model", found=found, **context)
        self.found = found
        self._init_kwargs = {"found": found, **context}


class PlannerConfigError(PlannerError, ValueError):
    """A planner setting out of range, of the wrong shape, or disagreeing with the model; ``key`` names it."""

    def __init__(self, message: str, *, key: str, **context: Any) -> None:
        super().__init__(f"{key}: {message}", status="bad_config", key=key, **context)
        self.key = key
        self.detail = message
        self._init_kwargs = {"key": key, **context}
