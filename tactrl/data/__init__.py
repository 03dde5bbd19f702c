"""Data collection and storage: Collector loops, sequence replay buffers on memmap, the collect job."""

from ._buffers import TRAJ_KEY, sequence_buffer
from ._collect import CollectStats, collect_episodes
from ._run import collect_run, make_env_factory, open_recorder_hooks

__all__ = ["TRAJ_KEY", "CollectStats", "collect_episodes", "collect_run", "make_env_factory",
           "open_recorder_hooks", "sequence_buffer"]
