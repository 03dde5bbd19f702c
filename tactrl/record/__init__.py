"""MCAP recording and offline replay: TensorDicts -> MCAP (one channel per key) -> TensorDict datasets.

``Recorder`` writes (crash-safe: small chunks straight to the OS, closed with a summary on
SIGINT/SIGTERM); ``iter_episodes`` / ``McapDataset`` read back (a killed writer's file reads up to its
open chunk, with a warning saying what was lost); ``recover`` rewrites such a file whole;
``inspect_recording`` is what ``tools/mcap_info.py`` prints.
"""

from ._dataset import EPISODE_KEY, FILE_KEY, RECORDED_TRAJ_KEY, McapDataset
from ._errors import (
    CorruptChunkError, MissingChannelError, RecorderClosedError, RecordingError, RecordingLossWarning,
    ShapeMismatchError, TruncatedRecordingError, UnknownSchemaError,
)
from ._reader import EpisodeData, RecordingMeta, ScanReport, iter_episodes, read_meta, recording_files, scan
from ._recorder import TRAJ_KEY, MultiRate, Recorder, RecorderStats, as_key, open_run_recorder
from ._repair import RecoveryReport, inspect_recording, recover
from ._schema import EPISODE_TOPIC, file_descriptor_set, key_topic

__all__ = [
    "EPISODE_KEY",
    "EPISODE_TOPIC",
    "FILE_KEY",
    "RECORDED_TRAJ_KEY",
    "TRAJ_KEY",
    "CorruptChunkError",
    "EpisodeData",
    "McapDataset",
    "MissingChannelError",
    "MultiRate",
    "Recorder",
    "RecorderClosedError",
    "RecorderStats",
    "RecordingError",
    "RecordingLossWarning",
    "RecordingMeta",
    "RecoveryReport",
    "ScanReport",
    "ShapeMismatchError",
    "TruncatedRecordingError",
    "UnknownSchemaError",
    "as_key",
    "file_descriptor_set",
    "inspect_recording",
    "iter_episodes",
    "key_topic",
    "open_run_recorder",
    "read_meta",
    "recording_files",
    "recover",
    "scan",
]
