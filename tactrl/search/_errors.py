"""The search room's one root exception: every failure names the argument (or config key) and, for
per-sample checks, the sample index."""

from __future__ import annotations


class SearchError(ValueError):
    """A search distribution, sample batch, reward batch, config or checkpoint that cannot be used.

    Attributes:
        key: the argument or config key concerned (``"cov"``, ``"rewards"``, ``"epsilon"``, ...), or ``None``.
        index: the sample index concerned (row of ``samples`` / entry of ``rewards``), or ``None``.
        detail: the message without the location prefix.
    """

    def __init__(self, message: str, *, key: str | None = None, index: int | None = None) -> None:
        self.key = key
        self.index = index
        self.detail = message
        where = []
        if key is not None:
            where.append(key)
        if index is not None:
            where.append(f"index {index}")
        super().__init__(f"{' '.join(where)}: {message}" if where else message)

    def __reduce__(self):  # keep the context through pickling (multiprocessing, joblib)
        return (_rebuild, (type(self), self.detail, self.key, self.index))


def _rebuild(cls, message, key, index):
    return cls(message, key=key, index=index)
