"""The collect job behind ``recipes/collect.py``: env + policy + Collector -> buffer, summary, plots."""

from __future__ import annotations

import logging
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import numpy as np
from hydra.utils import instantiate
from omegaconf import DictConfig
from torchrl.envs import EnvBase, ParallelEnv, SerialEnv

from ..runs import RunDir
from ._buffers import save_buffer, sequence_buffer
from ._collect import collect_episodes

log = logging.getLogger(__name__)


def make_env_factory(env_cfg: DictConfig, num_envs: int = 1, parallel: bool = True):
    """A picklable-enough factory building the configured env (or a batch of them)."""

    def single() -> EnvBase:
        return instantiate(env_cfg, _convert_="object")

    if num_envs <= 1:
        return single
    cls = ParallelEnv if parallel else SerialEnv
    return lambda: cls(num_envs, single)


def collect_run(cfg: DictConfig, run_dir: str | Path) -> dict[str, Any]:
    """Run the collect recipe in ``run_dir``; returns (and writes) ``summary.json``."""
    run = RunDir(run_dir)
    c = cfg.collect
    probe = instantiate(cfg.env, _convert_="object")
    episode_steps = int(probe.world.episode_steps)
    step_s = float(probe.world.step_s)
    params = probe.params_dict() if hasattr(probe, "params_dict") else {}
    probe.close()
    make_env = make_env_factory(cfg.env, int(c.num_envs), bool(c.parallel))
    policy = instantiate(cfg.policy, seed=int(cfg.seed))
    buffer = sequence_buffer(run.root / "buffer", capacity=int(c.rollouts) * episode_steps, slice_len=int(c.slice_len))
    logger = run.logger(cfg.logger.kind)
    with ExitStack() as stack:
        hooks = open_recorder_hooks(cfg, run, params, stack)
        stats = collect_episodes(make_env, policy, episodes=int(c.rollouts), episode_steps=episode_steps,
                                 step_s=step_s, buffer=buffer, logger=logger, hooks=hooks,
                                 progress=bool(c.progress), seed=int(cfg.seed))
    save_buffer(buffer, run.root / "buffer")
    data = buffer[:]
    summary: dict[str, Any] = {
        "pairs": stats.pairs,
        "episodes": stats.episodes,
        "sim_seconds": stats.sim_seconds,
        "wall_seconds": stats.wall_seconds,
        "realtime_factor": stats.realtime_factor,
        "seed": int(cfg.seed),
        "buffer_dir": str(run.root / "buffer"),
        "slice_len": int(c.slice_len),
    }
    nxt = data["next"]
    if ("state", "cable_tension") in nxt.keys(include_nested=True):
        tension = nxt["state", "cable_tension"].numpy().reshape(-1)
        length = nxt["state", "cable_length"].numpy().reshape(-1)
        angle = nxt["state", "cable_angle"].numpy().reshape(-1)
        summary.update(
            tension_n={"min": float(tension.min()), "mean": float(tension.mean()), "max": float(tension.max())},
            cable_length_m={"min": float(length.min()), "max": float(length.max())},
            cable_angle_deg={"min": float(np.degrees(angle.min())), "max": float(np.degrees(angle.max()))},
            projected_fraction=float(nxt["safety", "projected"].float().mean()),
        )
        _cable_plots(run, data, probe.sensor.markers_mm, episode_steps, step_s, int(c.plot_fields))
    run.write_summary(summary)
    log.info("collected %d pairs (%.0f sim s) in %.1f s wall -> %s", stats.pairs, stats.sim_seconds,
             stats.wall_seconds, run.root)
    return summary


def open_recorder_hooks(cfg: DictConfig, run: RunDir, params: dict[str, Any], stack: ExitStack) -> list:
    """Batch hooks for ``cfg.recorder`` (``off``: none)."""
    kind = cfg.recorder.kind
    if kind == "off":
        return []
    raise ValueError(f"recorder.kind must be 'off' or 'mcap', got {kind!r}")


def _cable_plots(run: RunDir, data, grid_mm: np.ndarray, episode_steps: int, step_s: float, n_fields: int) -> None:
    from ..viz import plot_cable_coverage, plot_marker_fields

    nxt = data["next"]
    plot_cable_coverage(nxt["state", "cable_length"].numpy(), nxt["state", "cable_angle"].numpy(),
                        nxt["state", "cable_tension"].numpy(), run.plots / "coverage.png")
    if n_fields > 0:
        idx = np.linspace(0, min(episode_steps, len(data)) - 1, n_fields).round().astype(int)
        fields = nxt["tactile", "markers"][idx].numpy()
        titles = [f"t={nxt['time', 'sim'][i].item():.1f} s, T={nxt['state', 'cable_tension'][i].item():.1f} N, "
                  f"a={np.degrees(nxt['state', 'cable_angle'][i].item()):.0f} deg" for i in idx]
        plot_marker_fields(fields, grid_mm, run.plots / "marker_fields.png", titles)



