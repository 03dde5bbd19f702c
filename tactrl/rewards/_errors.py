"""The rewards room's one root exception."""

from __future__ import annotations


class RewardError(ValueError):
    """Traces, weights or a representation that cannot be used; ``what`` names the argument or representation."""

    def __init__(self, message: str, what: str | None = None) -> None:
        super().__init__(message)
        self.what = what


class RepresentationError(RewardError):
    """Traces that do not fit a tactile representation (wrong channel count, not fitted, non-finite)."""
