"""The collect job behind ``recipes/collect.py``: env + policy + Collector -> buffer, summary, plots."""

from __future__ import annotations

import json
import logging
from contextlib import ExitStack
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf
from torchrl.envs import EnvBase, ParallelEnv, SerialEnv

from ..runs import RunDir, atomic_write_json
from ._buffers import load_sequence_buffer, save_buffer, sequence_buffer
from ._collect import CollectStats, collect_episodes
from ._ray import check_collect_backend, collect_episodes_ray

log = logging.getLogger(__name__)


def make_env_factory(env_cfg: DictConfig, num_envs: int = 1, parallel: bool = True, first_episode: int = 0):
    """A factory building the configured env (or a batch of them), starting at ``first_episode``."""

    def single() -> EnvBase:
        extra = {"first_episode": first_episode} if first_episode else {}
        return instantiate(env_cfg, _convert_="object", **extra)

    if num_envs <= 1:
        return single
    cls = ParallelEnv if parallel else SerialEnv
    return lambda: cls(num_envs, single)


def collect_run(cfg: DictConfig, run_dir: str | Path) -> dict[str, Any]:
    """Run the collect recipe in ``run_dir``; returns (and writes) ``summary.json``."""
    run = RunDir(run_dir)
    c = cfg.collect
    backend = check_collect_backend(cfg)
    probe = instantiate(cfg.env, _convert_="object")
    episode_steps = int(probe.world.episode_steps)
    step_s = float(probe.world.step_s)
    params = probe.params_dict() if hasattr(probe, "params_dict") else {}
    probe.close()
    n_envs = max(int(c.num_envs), 1)
    buffer, done = _open_buffer(run, cfg, episode_steps, step_s, n_envs)
    make_env = make_env_factory(cfg.env, n_envs, bool(c.parallel), first_episode=done.episodes // n_envs)
    policy = instantiate(cfg.policy, seed=int(cfg.seed))
    logger = run.logger(cfg.logger.kind)

    def checkpoint(stats: CollectStats) -> None:
        save_buffer(buffer, run.root / "buffer")  # in place: metadata only
        atomic_write_json(run.checkpoints / "collect.json", {"episodes": stats.episodes, "pairs": stats.pairs,
                                                             "wall_seconds": stats.wall_seconds})

    with ExitStack() as stack:
        earlier = buffer[: done.pairs].reshape(done.episodes, episode_steps) if done.episodes else None
        hooks = open_recorder_hooks(cfg, run, params, stack, model_path=getattr(probe, "model_path", None),
                                    earlier=earlier)
        collect = (partial(collect_episodes_ray, cfg.env, workers=n_envs, ray_cfg=c.ray) if backend == "ray"
                   else partial(collect_episodes, make_env))
        stats = collect(policy, episodes=int(c.rollouts), episode_steps=episode_steps,
                        step_s=step_s, buffer=buffer, logger=logger, hooks=hooks,
                        progress=bool(c.progress), seed=int(cfg.seed), done=done, on_batch=checkpoint)
    save_buffer(buffer, run.root / "buffer")
    resumed = done.episodes
    data = buffer[:]
    summary: dict[str, Any] = {
        "pairs": stats.pairs,
        "episodes": stats.episodes,
        "sim_seconds": stats.sim_seconds,
        "wall_seconds": stats.wall_seconds,
        "realtime_factor": stats.realtime_factor,
        "seed": int(cfg.seed),
        "resumed_from_episode": resumed,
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


def _open_buffer(run: RunDir, cfg: DictConfig, episode_steps: int, step_s: float,
                 n_envs: int) -> tuple[Any, CollectStats]:
    """A fresh buffer, or with ``resume=true`` the run folder's buffer cut to whole rounds of episodes."""
    c = cfg.collect
    path = run.root / "buffer"
    capacity = int(c.rollouts) * episode_steps
    saved = (path / "storage" / "storage_metadata.json").is_file()
    if saved and not cfg.resume:
        raise FileExistsError(f"{path} already holds a buffer: pass resume=true to continue this run, "
                              "or run in a new folder")
    if not saved:
        if cfg.resume:
            log.warning("resume=true but %s holds no saved buffer: starting from scratch", path)
        return sequence_buffer(path, capacity=capacity, slice_len=int(c.slice_len)), CollectStats()
    # the checkpoint (written atomically after the buffer) is the truth; the buffer may be one batch ahead
    progress = run.checkpoints / "collect.json"
    ckpt = json.loads(progress.read_text()) if progress.is_file() else None
    buffer = load_sequence_buffer(path, slice_len=int(c.slice_len), length=None if ckpt is None else ckpt["pairs"])
    if buffer._storage._storage.shape[0] != capacity:  # noqa: SLF001 - the memmap's row count
        raise ValueError(f"{path} was made for {buffer._storage._storage.shape[0]} rows; resume with the same "
                         f"collect.rollouts and env.world.episode_steps (now {capacity} rows)")
    rounds = len(buffer) // (episode_steps * n_envs)
    episodes = min(rounds * n_envs, int(c.rollouts))
    buffer = load_sequence_buffer(path, slice_len=int(c.slice_len), length=episodes * episode_steps)
    wall = float(ckpt["wall_seconds"]) if ckpt is not None else 0.0
    log.info("resuming %s: %d of %d episodes already collected", run.root, episodes, int(c.rollouts))
    return buffer, CollectStats(pairs=episodes * episode_steps, episodes=episodes,
                                sim_seconds=episodes * episode_steps * step_s, wall_seconds=wall)


def open_configured_recorder(recorder_cfg: DictConfig | None, folder: Path, file: str | None = None,
                             **provenance: Any):
    """The recorder a recipe's ``recorder`` config asks for: ``off`` (or absent) None, ``mcap`` a
    :class:`tactrl.record.Recorder` in ``folder`` (``file`` overrides the configured file name)."""
    kind = "off" if recorder_cfg is None else recorder_cfg.kind
    if kind == "off":
        return None
    if kind != "mcap":
        raise ValueError(f"recorder.kind must be 'off' or 'mcap', got {kind!r}")
    from ..record import open_run_recorder

    options = OmegaConf.to_container(recorder_cfg, resolve=True)
    if file is not None:
        options["file"] = file
    return open_run_recorder(options, folder, **provenance)


def open_recorder_hooks(cfg: DictConfig, run: RunDir, params: dict[str, Any], stack: ExitStack,
                        model_path: str | Path | None = None, earlier: Any | None = None) -> list:
    """Batch hooks for ``cfg.recorder``: ``off`` none; ``mcap`` a :class:`tactrl.record.Recorder` writing each
    batch to ``recordings/`` with the resolved config, params and MJCF model (closed with ``stack``).

    ``earlier``: on resume, the episodes already in the buffer ``[E, T]``. The interrupted recordings
    (which may hold a cut-off or a not-yet-checkpointed episode that the resumed run collects again) are
    kept aside as ``*.mcap.interrupted``, and the new recording starts with ``earlier``, so
    ``recordings/`` holds every episode exactly once."""
    if cfg.recorder.kind == "off":
        return []
    if earlier is not None and cfg.recorder.kind == "mcap":
        for old in sorted(run.recordings.glob("*.mcap")):
            aside = old.with_name(old.name + ".interrupted")
            k = 0
            while aside.exists():
                k += 1
                aside = old.with_name(f"{old.name}.interrupted.{k}")
            old.rename(aside)
            log.warning("resume: kept the interrupted recording %s aside as %s", old.name, aside.name)
    recorder = stack.enter_context(open_configured_recorder(
        cfg.recorder, run.recordings, config=OmegaConf.to_container(cfg, resolve=True), params=params,
        model_path=model_path))
    if earlier is not None:
        for episode in earlier:  # [T] each, in collection order
            recorder.write(episode.unsqueeze(0))
            recorder.end_episode()
    log.info("recording to %s", recorder.path)
    return [recorder.write]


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



