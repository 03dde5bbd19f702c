"""The ``RecordingError`` family: every failure names the file, the channel (topic) and the byte offset."""

from __future__ import annotations

from functools import partial
from pathlib import Path


class RecordingError(ValueError):
    """A recording that cannot be written or read as asked; ``path``, ``channel`` (topic) and ``offset`` (byte
    offset of the record concerned) say where, ``None`` where they do not apply."""

    def __init__(self, message: str, *, path: str | Path | None = None, channel: str | None = None,
                 offset: int | None = None) -> None:
        self.path, self.channel, self.offset = None if path is None else Path(path), channel, offset
        self.detail = message
        where = [str(self.path)] * (path is not None) + [f"channel {channel}"] * (channel is not None) + \
            [f"byte {offset}"] * (offset is not None)
        super().__init__(f"{', '.join(where)}: {message}" if where else message)

    def __reduce__(self):  # keep the context (and notes, ``add_note``) through pickling (multiprocessing, joblib)
        return (partial(type(self), path=self.path, channel=self.channel, offset=self.offset), (self.detail,),
                self.__dict__)


class TruncatedRecordingError(RecordingError):
    """The file ends before any readable data (or mid-record, under ``strict``)."""


class CorruptChunkError(RecordingError):
    """A chunk whose CRC does not match or whose compressed data cannot be decompressed."""


class UnknownSchemaError(RecordingError):
    """A channel whose schema is not one tactrl wrote (so its messages cannot become tensors)."""


class MissingChannelError(RecordingError):
    """A requested topic that the recording does not have."""


class ShapeMismatchError(RecordingError):
    """A message (or a written tensor) whose shape or size does not match its channel's schema."""


class RecorderClosedError(RecordingError):
    """``write`` on a recorder that was closed (for instance by SIGTERM)."""


class RecordingLossWarning(UserWarning):
    """Data was lost (truncation, a bad chunk, an episode cut short); the readable part was returned."""
