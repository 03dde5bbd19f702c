"""Data collection and storage: Collector loops, sequence replay buffers on memmap, the collect job."""

from ._buffers import TRAJ_KEY, load_sequence_buffer, save_buffer, sequence_buffer
from ._collect import CollectStats, collect_episodes
from ._run import collect_run, make_env_factory, open_recorder_hooks

__all__ = ["TRAJ_KEY", "CollectStats", "collect_episodes", "collect_run", "load_sequence_buffer", "make_env_factory",
           "open_recorder_hooks", "save_buffer", "sequence_buffer"]
