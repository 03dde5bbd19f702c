"""Run folders: atomic writes, summary.json, TorchRL loggers under metrics/."""

from ._rundir import RunDir, atomic_write_bytes, atomic_write_json, guard_run_folder

__all__ = ["RunDir", "atomic_write_bytes", "atomic_write_json", "guard_run_folder"]
