"""Data collection and storage: Collector loops, sequence replay buffers on memmap, the collect job."""

from ._buffers import TRAJ_KEY, load_sequence_buffer, save_buffer, sequence_buffer
from ._collect import CollectStats, collect_episodes
from ._flip_demos import flip_demos_run, flip_metrics, flip_traces, rollout_demo, run_family
from ._replay import channel_stats, rebuild_buffer, replay_run, rerun_episode, rerun_recordings
from ._run import collect_run, make_env_factory, open_configured_recorder, open_recorder_hooks

__all__ = ["TRAJ_KEY", "CollectStats", "collect_episodes", "collect_run", "load_sequence_buffer", "make_env_factory",
           "open_recorder_hooks", "save_buffer", "sequence_buffer",
           "channel_stats", "rebuild_buffer", "replay_run", "rerun_episode", "rerun_recordings"]
__all__ += ["open_configured_recorder"]
__all__ += ["flip_demos_run", "flip_metrics", "flip_traces", "rollout_demo", "run_family"]
from ._world_models import (CompareWorldModels, compare_world_model_runs, load_model_frames, train_latent_gp_run,
                            train_world_model_run)

__all__ += ["CompareWorldModels", "compare_world_model_runs", "load_model_frames", "train_latent_gp_run",
            "train_world_model_run"]
from ._mpc_run import draw_pairs, load_planning_models, run_mpc_run

__all__ += ["draw_pairs", "load_planning_models", "run_mpc_run"]
from ._cable_pipeline import cable_pipeline_run

__all__ += ["cable_pipeline_run"]
