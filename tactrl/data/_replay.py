"""The replay job behind ``recipes/replay.py``: recordings -> replay buffer, a determinism check, channel stats."""

from __future__ import annotations

import logging
import math
import warnings
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDict, TensorDictBase

from ..envs import complete_recorded_cable_config
from ..record import McapDataset, RecordingError, RecordingLossWarning, iter_episodes, read_meta, recording_files
from ..runs import RunDir, guard_run_folder
from ._buffers import TRAJ_KEY, save_buffer, sequence_buffer

log = logging.getLogger(__name__)

FILE_KEY, EPISODE_KEY, RECORDED_TRAJ_KEY = McapDataset.FILE_KEY, McapDataset.EPISODE_KEY, McapDataset.RECORDED_TRAJ_KEY
EPISODE_SEED_KEY = ("meta", "episode_seed")
RESET_SEED_KEY = ("meta", "reset_seed")


def replay_run(cfg: DictConfig, run_dir: str | Path) -> dict[str, Any]:
    """Run the replay recipe in ``run_dir``: (a) a replay buffer rebuilt from ``cfg.recordings``, (b) the
    recorded actions re-run in each recording's env (rebuilt from its embedded config) with the largest
    deviation from the recorded observations, (c) per-channel statistics. Writes ``summary.json``."""
    files = recording_files(cfg.recordings)  # checked before the run folder is
    run = RunDir(run_dir)
    guard_run_folder(run.root, "replay", {"buffer", "metrics", "plots", "summary.json"})  # it never resumes
    filters = dict(topics=None if cfg.topics is None else list(cfg.topics), start_s=cfg.start_s, end_s=cfg.end_s,
                   strict=bool(cfg.strict))
    summary: dict[str, Any] = {"recordings": [str(f) for f in files]}
    if cfg.buffer:
        summary["buffer"] = rebuild_buffer(files, run.root / "buffer", int(cfg.slice_len), **filters)
    if cfg.rerun_episodes:
        summary["rerun"] = rerun_recordings(files, None if cfg.rerun_episodes < 0 else int(cfg.rerun_episodes))
    if cfg.stats:
        summary["channels"] = channel_stats(files, **filters)
    run.write_summary(summary)
    log.info("replayed %d recording(s) -> %s", len(files), run.root)
    return summary


def rebuild_buffer(files: list[Path], path: Path, slice_len: int, **filters) -> dict[str, Any]:
    """Every episode into a :func:`sequence_buffer` at ``path`` (dataset-wide trajectory ids)."""
    lengths = [ep.length for ep in iter_episodes(files, count_only=True, **filters)]
    if not lengths:
        raise RecordingError(f"no episodes (with the filters {filters}) in {[str(f) for f in files]}", path=files[0])
    buffer = sequence_buffer(path, capacity=sum(lengths), slice_len=slice_len)
    fidx = {f: i for i, f in enumerate(files)}
    n_eps = 0
    with warnings.catch_warnings():  # the counting pass warned already
        warnings.simplefilter("ignore", RecordingLossWarning)
        for ep in iter_episodes(files, **filters):
            td = ep.td
            if TRAJ_KEY in td.keys(include_nested=True):
                td.set(RECORDED_TRAJ_KEY, td.get(TRAJ_KEY))
            td.set(TRAJ_KEY, torch.full((ep.length,), n_eps, dtype=torch.int64))
            td.set(FILE_KEY, torch.full((ep.length,), fidx[ep.path], dtype=torch.int64))
            td.set(EPISODE_KEY, torch.full((ep.length,), ep.episode, dtype=torch.int64))
            buffer.extend(td)
            n_eps += 1
    save_buffer(buffer, path)
    out: dict[str, Any] = {"dir": str(path), "transitions": len(buffer), "episodes": n_eps, "slice_len": slice_len}
    if min(lengths) >= slice_len:
        seq = buffer.sample().reshape(-1, slice_len)  # its own batch (a size here would make torchrl warn)
        out["sampled_sequences_within_one_episode"] = bool((seq[TRAJ_KEY] == seq[TRAJ_KEY][:, :1]).all())
    return out


def rerun_recordings(files: list[Path], max_episodes: int | None) -> dict[str, Any]:
    """Re-run recorded actions in the recording's env; the largest deviation from what was recorded."""
    per_key: dict[str, float] = {}
    mismatched: dict[str, int] = {}
    n_eps, n_steps, how = 0, 0, set()
    for f in files:
        meta = read_meta(f)
        if meta.config is None or "env" not in meta.config:
            raise RecordingError("the recording has no embedded config with an env to rebuild", path=f)
        env_cfg = meta.config["env"]
        if env_cfg.get("_target_") == "tactrl.envs.CableEnv":
            env_cfg, filled = complete_recorded_cable_config(env_cfg)
            if filled:
                log.info("%s predates %s: re-run with the values that reproduce the world it was made in (%s)",
                         f, ", ".join(filled), "tactrl.envs.PRE_REALISM_VALUES")
        env = instantiate(OmegaConf.create(env_cfg), _convert_="object")
        if meta.config["env"].get("seed") is None and meta.config.get("seed") is not None:
            # the run seeded its env with the recipe's seed: that also fixes per-unit sensor draws
            # (e.g. BioTac electrode baselines); per-episode seeds, where recorded, then pick each episode
            env.set_seed(int(meta.config["seed"]))
        try:
            for ep in iter_episodes(f):
                if max_episodes is not None and n_eps >= max_episodes:
                    break
                if "action" not in ep.td.keys():
                    raise RecordingError(f"episode {ep.episode} has no recorded action to re-run", path=f)
                dev, mis, mode = rerun_episode(env, ep.td)
                how.add(mode)
                for k, v in dev.items():
                    per_key[k] = max(per_key.get(k, 0.0), v)
                for k, v in mis.items():
                    mismatched[k] = mismatched.get(k, 0) + v
                n_eps += 1
                n_steps += ep.length
        finally:
            env.close()
    worst = max(per_key.values(), default=0.0)
    return {"episodes": n_eps, "steps": n_steps, "max_abs_deviation": worst,
            "max_abs_deviation_by_key": dict(sorted(per_key.items())), "mismatched_flags": mismatched,
            "reset": sorted(how)}


def _observation_keys(env) -> set:
    return {k if isinstance(k, tuple) else (k,) for k in env.observation_spec.keys(True, True)}


def rerun_episode(env, rec: TensorDictBase) -> tuple[dict[str, float], dict[str, int], str]:
    """Step ``env`` with ``rec["action"]`` from the recorded initial state (reset seed where recorded).

    Returns max |env - recorded| per float key (over the reset observation and every next observation),
    the count of mismatched non-float values per key, and how the env was reset.
    """
    obs_keys = _observation_keys(env) | {("reward",), ("done",), ("terminated",), ("truncated",)}
    if EPISODE_SEED_KEY in rec.keys(include_nested=True):
        seed = rec.get(EPISODE_SEED_KEY)[0]
        td = env.reset(TensorDict({RESET_SEED_KEY: seed.clone()}, batch_size=env.batch_size))
        mode = "episode_seed"
    else:
        td = env.reset()
        mode = "sequential"
    dev: dict[str, float] = {}
    mis: dict[str, int] = {}
    _compare(td, rec[0], obs_keys, dev, mis)
    for t in range(rec.shape[0]):
        td.set("action", rec.get("action")[t])
        td = env.step(td)
        _compare(td.get("next"), rec.get("next")[t], obs_keys, dev, mis)
        td = env.step_mdp(td)
    return dev, mis, mode


def _compare(got: TensorDictBase, want: TensorDictBase, keys: Iterable, dev: dict, mis: dict) -> None:
    for key in keys:
        if key not in want.keys(include_nested=True) or key not in got.keys(include_nested=True):
            continue
        a, b = got.get(key), want.get(key)
        name = "/".join(key)
        if a.shape != b.shape:
            raise ValueError(f"re-run: key {name} has shape {list(a.shape)} in the env, {list(b.shape)} recorded")
        if a.dtype.is_floating_point:
            a64, b64 = a.to(torch.float64), b.to(torch.float64)
            both_nan = torch.isnan(a64) & torch.isnan(b64)
            d = torch.where(both_nan, torch.zeros_like(a64), (a64 - b64).abs())
            d = torch.nan_to_num(d, nan=math.inf)
            dev[name] = max(dev.get(name, 0.0), float(d.max()) if d.numel() else 0.0)
        else:
            mis[name] = mis.get(name, 0) + int((a != b).sum())


def channel_stats(files: list[Path], **filters) -> dict[str, dict[str, Any]]:
    """Per channel (topic): messages, dtype, shape, and min/mean/std/max/non-finite over every element."""
    acc: dict[str, dict[str, Any]] = {}
    for ep in iter_episodes(files, **filters):
        td = ep.td
        for key, (role, topic) in ep.roles.items():
            if role == "state" and ep.mode == "transitions":
                v = torch.cat([td.get(key), td.get(("next", *key))[-1:]])
            elif role == "next":
                v = td.get(("next", *key))
            else:
                v = td.get(key)
            a = acc.setdefault(topic, {"messages": 0, "dtype": str(v.dtype).removeprefix("torch."),
                                       "shape": list(v.shape[1:]), "n": 0, "sum": 0.0, "sumsq": 0.0,
                                       "min": math.inf, "max": -math.inf, "non_finite": 0})
            a["messages"] += v.shape[0]
            x = v.detach().to(torch.float64).reshape(-1).numpy()
            fin = np.isfinite(x)
            a["non_finite"] += int((~fin).sum())
            x = x[fin]
            if x.size:
                a["n"] += int(x.size)
                a["sum"] += float(x.sum())
                a["sumsq"] += float(np.square(x).sum())
                a["min"] = min(a["min"], float(x.min()))
                a["max"] = max(a["max"], float(x.max()))
    out = {}
    for topic, a in sorted(acc.items()):
        n = a.pop("n")
        s, ss = a.pop("sum"), a.pop("sumsq")
        mean = s / n if n else math.nan
        a.update(mean=mean, std=math.sqrt(max(ss / n - mean * mean, 0.0)) if n else math.nan)
        if not n:
            a["min"] = a["max"] = math.nan
        out[topic] = a
    return out
