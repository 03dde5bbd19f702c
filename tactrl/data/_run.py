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

from ..config import ConfigError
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
    """Run the collect recipe in ``run_dir``; returns (and writes) ``summary.json``. Every config value is
    checked first (:class:`tactrl.config.ConfigError` naming the key), before the run folder gets content."""
    from ..config import instantiate_env, validate_collect

    c = cfg.collect
    validate_collect(cfg)
    backend = check_collect_backend(cfg)
    probe = instantiate_env(cfg.env)
    episode_steps = int(probe.world.episode_steps)
    step_s = float(probe.world.step_s)
    params = probe.params_dict() if hasattr(probe, "params_dict") else {}
    shapes = {"/".join(k if isinstance(k, tuple) else (k,)): tuple(v.shape)
              for k, v in (probe.observation_spec.items(True, True))}
    probe.close()
    validate_collect(cfg, episode_steps, tuple(probe.action_spec.shape), shapes)
    run = RunDir(run_dir)
    check_run_folder(run.root)
    n_envs = int(c.num_envs)
    buffer, done = _open_buffer(run, cfg, episode_steps, step_s, n_envs)
    finished = done.episodes >= int(c.rollouts)  # resume=true on a finished run: nothing to collect or record
    make_env = make_env_factory(cfg.env, n_envs, bool(c.parallel), first_episode=done.episodes // n_envs)
    policy = instantiate(cfg.policy, seed=int(cfg.seed))
    logger = run.logger(cfg.logger.kind)

    def checkpoint(stats: CollectStats) -> None:
        save_buffer(buffer, run.root / "buffer")  # in place: metadata only
        atomic_write_json(run.checkpoints / "collect.json", {"episodes": stats.episodes, "pairs": stats.pairs,
                                                             "wall_seconds": stats.wall_seconds})

    with ExitStack() as stack:
        # the buffer's own "index" key is not collected data: the re-recorded episodes leave it out
        earlier = buffer[: done.pairs].exclude("index").reshape(done.episodes, episode_steps) if done.episodes else None
        hooks = [] if finished else open_recorder_hooks(cfg, run, params, stack, env=probe, earlier=earlier)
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
    grid = getattr(getattr(probe, "sensor", None), "markers_mm", None)  # sim GelSight or a hardware driver's
    if ("tactile", "markers") in nxt.keys(include_nested=True) and grid is not None:
        _cable_plots(run, data, grid, episode_steps, step_s, int(c.plot_fields))
    run.write_summary(summary)
    log.info("collected %d pairs (%.0f sim s) in %.1f s wall -> %s", stats.pairs, stats.sim_seconds,
             stats.wall_seconds, run.root)
    return summary


_RUN_ENTRIES = {".hydra", "metrics", "checkpoints", "plots", "buffer", "recordings", "summary.json"}
_BUFFER_ENTRIES = {"storage", "sampler", "writer", "buffer_metadata.json", "prefetch.pkl"}  # what torchrl writes


def check_run_folder(root: Path) -> None:
    """Refuse a folder that holds what a tactrl run does not write (tactrl deletes nothing it did not write):
    a non-empty folder that is not a run, or a ``buffer/`` with foreign files; ``FileExistsError`` naming it."""
    foreign = sorted(p.name for p in root.iterdir() if p.name not in _RUN_ENTRIES and p.suffix != ".log")
    if foreign:
        raise FileExistsError(f"{root} is not empty and not a tactrl run folder (it holds {foreign[:5]}); "
                              "refusing to collect into it: choose a new hydra.run.dir")
    buf = root / "buffer"
    odd = sorted(str(p.relative_to(buf)) for p in buf.rglob("*") if p.is_file() and
                 (p.relative_to(buf).parts[0] not in _BUFFER_ENTRIES or p.suffix not in (".memmap", ".json", ".pkl")))
    if odd:
        raise FileExistsError(f"{buf} holds files tactrl did not write ({odd[:5]}); refusing to write the buffer "
                              "there: move them or choose a new hydra.run.dir")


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
    if buffer.storage.max_size != capacity:
        raise ConfigError(f"resume: {path} was made for {buffer.storage.max_size} rows; resume with the same "
                         f"collect.rollouts and env.world.episode_steps (now {capacity} rows)")
    # whole rounds of n_envs episodes; a full buffer is done even where its last round was short (rollouts % num_envs)
    rounds = len(buffer) // (episode_steps * n_envs)
    episodes = int(c.rollouts) if len(buffer) >= capacity else min(rounds * n_envs, int(c.rollouts))
    buffer = load_sequence_buffer(path, slice_len=int(c.slice_len), length=episodes * episode_steps)
    wall = float(ckpt["wall_seconds"]) if ckpt is not None else 0.0
    log.info("resuming %s: %d of %d episodes already collected", run.root, episodes, int(c.rollouts))
    return buffer, CollectStats(pairs=episodes * episode_steps, episodes=episodes,
                                sim_seconds=episodes * episode_steps * step_s, wall_seconds=wall)


def open_configured_recorder(recorder_cfg: DictConfig | None, folder: Path, file: str | None = None,
                             env: Any = None, **provenance: Any):
    """The recorder a recipe's ``recorder`` config asks for: ``off`` (or absent) None, ``mcap`` a
    :class:`tactrl.record.Recorder` in ``folder`` (``file`` overrides the configured file name) with ``env``'s
    MJCF among its attachments (read only when recording)."""
    kind = "off" if recorder_cfg is None else recorder_cfg.kind
    if kind == "off":
        return None
    if kind != "mcap":
        raise ValueError(f"recorder.kind must be 'off' or 'mcap', got {kind!r}")
    from ..record import Recorder

    if env is not None:
        provenance["attachments"] = [*provenance.get("attachments", ()), *getattr(env, "mjcf_attachments", list)()]

    o = OmegaConf.to_container(recorder_cfg, resolve=True)
    name = Path(str(file if file is not None else o.get("file", "recording.mcap")))
    path, k = folder / name, 0
    while path.exists():  # a resumed run keeps what it recorded before: collect.1.mcap, ...
        k += 1
        path = folder / f"{name.stem}.{k}{name.suffix or '.mcap'}"
    return Recorder(path, chunk_size=int(o.get("chunk_kib", 64)) * 1024, compression=str(o.get("compression", "zstd")),
                    crc=bool(o.get("crc", True)), fsync=bool(o.get("fsync", False)), time_key=o.get("time_key") or None,
                    exclude=list(o.get("exclude") or ()), multirate=dict(o.get("multirate") or {}),
                    live=bool(o.get("live", False)), live_host=str(o.get("live_host", "127.0.0.1")),
                    live_port=int(o.get("live_port", 8765)), flush_s=float(o.get("flush_s", 0.2)), **provenance)


def open_recorder_hooks(cfg: DictConfig, run: RunDir, params: dict[str, Any], stack: ExitStack,
                        env: Any = None, earlier: Any | None = None) -> list:
    """Batch hooks for ``cfg.recorder``: ``off`` none; ``mcap`` a :class:`tactrl.record.Recorder` writing each
    batch to ``recordings/`` with the resolved config, params and ``env``'s MJCF (closed with ``stack``).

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
        env=env))
    if earlier is not None:
        for episode in earlier:  # [T] each, in collection order
            recorder.write(episode.unsqueeze(0))
            recorder.end_episode()
    log.info("recording to %s", recorder.path)
    return [recorder.write]


def _cable_plots(run: RunDir, data, grid_mm: np.ndarray, episode_steps: int, step_s: float, n_fields: int) -> None:
    from ..viz import plot_cable_coverage, plot_marker_fields

    nxt = data["next"]
    truth = all(("state", k) in nxt.keys(include_nested=True) for k in ("cable_length", "cable_angle", "cable_tension"))
    if truth:  # the (d, alpha) coverage needs ground truth; a robot without motion capture has the fields only
        plot_cable_coverage(nxt["state", "cable_length"].numpy(), nxt["state", "cable_angle"].numpy(),
                            nxt["state", "cable_tension"].numpy(), run.plots / "coverage.png")
    if n_fields > 0:
        idx = np.linspace(0, min(episode_steps, len(data)) - 1, n_fields).round().astype(int)
        fields = nxt["tactile", "markers"][idx].numpy()
        titles = [f"t={nxt['time', 'sim'][i].item():.1f} s" + (
                  f", T={nxt['state', 'cable_tension'][i].item():.1f} N, "
                  f"a={np.degrees(nxt['state', 'cable_angle'][i].item()):.0f} deg" if truth else "") for i in idx]
        plot_marker_fields(fields, grid_mm, run.plots / "marker_fields.png", titles)



