"""The hardware room's exceptions: one root, :class:`HardwareError`, carrying what failed where."""

from __future__ import annotations

from typing import Any


class HardwareError(RuntimeError):
    """Root of tactrl.hardware's errors. ``context`` holds what failed (driver, operation, field, ...)."""

    def __init__(self, message: str, **context: Any) -> None:
        super().__init__(message)
        self.context = context


class LimitError(HardwareError, ValueError):
    """A safety limit that is not finite, not positive or not ordered; ``context['field']`` names it."""


class NonFiniteCommandError(HardwareError, ValueError):
    """A command with NaN or inf (or of the wrong shape or a non-floating dtype); the safe command in
    ``context['held']`` was sent."""


class SafetyViolationError(HardwareError):
    """A command that left the safety layer outside its limits (a bug: it is never sent)."""


class DriverError(HardwareError):
    """A driver operation failed (the device or server reported an error)."""


class DriverTimeoutError(DriverError):
    """No reply within the driver's timeout (slow reply, dropped connection, server gone)."""


class InvalidReadingError(DriverError):
    """A reading that cannot be used: non-finite values, wrong shape, a frame too old."""


class FrameError(DriverError):
    """A camera frame that is missing (no frame from the device) or unusable (black, no contrast)."""


class HardwareReadError(HardwareError):
    """Reads kept failing after every retry: the env deactivated itself (robot stopped)."""


class EStopError(HardwareError):
    """The robot reports its emergency stop engaged: the env deactivated itself."""


class HardwareDeactivatedError(HardwareError):
    """The env was deactivated by an earlier fault (``context['cause']``); make a new env to go on."""


class ConnectionRefusedByServer(DriverError):
    """The server refused the connection (e.g. another client controls its robot, or another task)."""
