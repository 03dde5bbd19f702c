"""The ``PlannerError`` family: every failure carries a ``status`` naming what went wrong."""

from __future__ import annotations

from typing import Any


class PlannerError(RuntimeError):
    """A planner (export, MPC build or solve) that cannot do what was asked.

    Attributes:
        status: short machine-readable reason (``"unsupported_model"``, ``"bad_config"``,
            ``"infeasible"``, ``"non_finite"``, ``"solver_error"``, ...).
        context: further details (the offending key, type or value).
    """

    def __init__(self, message: str, *, status: str, **context: Any) -> None:
        self.status = status
        self.context = dict(context)
        self.detail = message
        super().__init__(f"[{status}] {message}")

    def __reduce__(self):  # keep the context through pickling (multiprocessing, joblib)
        return (_rebuild, (type(self), self.detail, self.status, self.context))


def _rebuild(cls, message, status, context):
    return cls(message, status=status, **context)


class UnsupportedModelError(PlannerError, TypeError):
    """A gpytorch model or likelihood the CasADi export does not cover; the message names what it found."""

    def __init__(self, message: str, *, found: str, **context: Any) -> None:
        super().__init__(message, status="unsupported_model", found=found, **context)
        self.found = found

    def __reduce__(self):
        ctx = dict(self.context)
        found = ctx.pop("found")
        return (_rebuild_unsupported, (self.detail, found, ctx))


def _rebuild_unsupported(message, found, context):
    return UnsupportedModelError(message, found=found, **context)


class PlannerConfigError(PlannerError, ValueError):
    """A planner setting out of range, of the wrong shape, or disagreeing with the model; names the key."""

    def __init__(self, message: str, *, key: str, **context: Any) -> None:
        super().__init__(f"{key}: {message}", status="bad_config", key=key, **context)
        self.key = key
        self.detail = message

    def __reduce__(self):
        ctx = dict(self.context)
        key = ctx.pop("key")
        return (_rebuild_config, (self.detail, key, ctx))


def _rebuild_config(message, key, context):
    return PlannerConfigError(message, key=key, **context)
