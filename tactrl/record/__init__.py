"""MCAP recording and offline replay: TensorDicts -> MCAP (one channel per key) -> TensorDict datasets.

``Recorder`` writes (foxglove-sdk; crash-safe chunks, closed with a summary on SIGINT/SIGTERM; ``live=True``
also serves the channels to the Foxglove app); ``iter_episodes`` / ``McapDataset`` read back (a killed
writer's file reads up to its open chunk, with a warning saying what was lost); ``recover`` rewrites such a
file whole; ``inspect_recording`` is what ``tools/mcap_info.py`` prints; ``read_meta`` gives a recording's
config, metadata and attachments.
"""

from ._dataset import McapDataset
from ._errors import (
    CorruptChunkError, MissingChannelError, RecorderClosedError, RecordingError, RecordingLossWarning,
    ShapeMismatchError, TruncatedRecordingError, UnknownSchemaError,
)
from ._reader import EpisodeData, RecordingMeta, iter_episodes, read_meta, recording_files
from ._recorder import MultiRate, Recorder
from ._repair import inspect_recording, recover

__all__ = [
    "CorruptChunkError", "EpisodeData", "McapDataset", "MissingChannelError", "MultiRate", "Recorder",
    "RecorderClosedError", "RecordingError", "RecordingLossWarning", "RecordingMeta", "ShapeMismatchError",
    "TruncatedRecordingError", "UnknownSchemaError", "inspect_recording", "iter_episodes", "read_meta",
    "recording_files", "recover",
]
