"""The learning room's one root exception."""

from __future__ import annotations


class LearningError(ValueError):
    """A learning run that cannot go on: a config that disagrees with its checkpoint or its nominal run, a
    missing or foreign run folder, a bad schedule. ``key`` names the config key, file or folder concerned."""

    def __init__(self, message: str, key: str | None = None) -> None:
        super().__init__(message)
        self.key = key

    def __reduce__(self):  # keep the context through pickling (joblib multiruns)
        return (type(self), (str(self), self.key))
