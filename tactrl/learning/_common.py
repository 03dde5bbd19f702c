"""Pieces both page-learning jobs use: seeds, the search, the initial covariance, episode summaries."""

from __future__ import annotations

import inspect
import logging
from typing import Any

import numpy as np
from pathlib import Path

from hydra.utils import get_class
from omegaconf import DictConfig, OmegaConf

from ..data import flip_metrics, open_configured_recorder
from ..primitives import DMP
from ._episodes import Episode
from ._errors import LearningError

log = logging.getLogger(__name__)

LEARNING_STREAM, EVAL_STREAM, STUDY_STREAM = 1, 2, 3
SUMMARY_METRICS = ("max_dpdc", "max_delectrode", "binder_displacement_mm", "final_page_angle_deg")
# A rollout flipped the page when it ends with the page at least this far over (deg, 0 flat, 180 flat on the other
# side): every demonstration family of the page world ends at 164-174 deg (tactrl/assets/page_flip/README.md), a
# page dropped short of vertical falls back to ~0.
FLIPPED_DEG = 150.0


def rollout_seed(seed: int, stream: int, index: int) -> int:
    """The reset seed of rollout ``index`` of a run seeded ``seed`` in ``stream`` (learning, evaluation, study):
    a function of the index alone, so a resumed run replays exactly the rollouts it would have run."""
    return int(np.random.SeedSequence([int(seed) & (2**63 - 1), int(stream), int(index)]).generate_state(1, np.uint64)[0]
               & np.uint64(2**63 - 1))


PAPER_POOL, PAPER_PER_UPDATE = 40, 5  # §2.5.2: a pool of 40 rollouts, then an update every five


def rollout_budget(rollouts: int | None, paper_updates: int, key: str = "learning.rollouts") -> int:
    """The search's rollout budget: ``rollouts``, or (None) the dissertation's ``paper_updates`` policy updates on
    §2.5.2's schedule, 40 + 5 (updates - 1) rollouts — the same for MORE and the CMA-ES baseline."""
    if rollouts is None:
        return PAPER_POOL + PAPER_PER_UPDATE * (int(paper_updates) - 1)
    if int(rollouts) < 1:
        raise LearningError(f"{key} must be >= 1, got {rollouts}", key)
    return int(rollouts)


def check_budget(total: int, search: Any, key: str = "learning.rollouts") -> None:
    """A budget below the search's first batch (MORE's ``initial_pool``, CMA-ES's ``popsize``) learns nothing."""
    for name in ("initial_pool", "popsize"):
        first = search.get(name) if hasattr(search, "get") else None
        if first is not None and total < int(first):
            raise LearningError(f"{key}: expected at least search.{name}={first} rollouts (the first update needs "
                                f"them; fewer learn nothing), got {total}", key)


def weight_responses(dmp: DMP, steps: int, step_s: float) -> np.ndarray:
    """Peak joint excursion (rad) per unit of each weight ``[J, N]``: the DMP is linear in its weights, so the
    trajectory moves by w * Y_ji(t) when weight (j, i) moves by w; this is max_t |Y_ji(t)|."""
    j, n = dmp.weights.shape
    basis = np.zeros((j * n, j, n))
    basis[np.arange(j * n), np.repeat(np.arange(j), n), np.tile(np.arange(n), j)] = 1.0
    y, _ = dmp.integrate(steps, step_s, weights=basis + dmp.weights)
    y0, _ = dmp.integrate(steps, step_s)
    resp = np.abs(y - y0).max(axis=1)  # [J*N, J]
    return resp[np.arange(j * n), np.repeat(np.arange(j), n)].reshape(j, n)


def exploration_cov(dmp: DMP, steps: int, step_s: float, exploration_rad: list[float]) -> np.ndarray:
    """§2.5.2's diagonal initial covariance "tuned based on preliminary data": each weight's standard deviation
    is the one that moves its joint's trajectory by ``exploration_rad[j]`` at most (its peak response), so every
    joint is explored by a set angle whatever its weights' scale — a weight the trajectory barely feels gets a
    wide spread, a sensitive one a narrow one (§2.5.2 widened the covariance where joints were sensitive; the
    scales per joint are the tuning knob, ``learning.exploration_rad``). Responses are floored at a tenth of the
    joint's largest, so the kernels at the phase's end (s -> 0, where eq. 2.2's factor s silences them) keep a
    finite spread."""
    delta = np.asarray(exploration_rad, dtype=np.float64)
    if delta.shape != (dmp.n_joints,) or not (np.isfinite(delta).all() and (delta > 0).all()):
        raise LearningError(f"learning.exploration_rad must be {dmp.n_joints} positive angles (rad), got "
                            f"{list(np.atleast_1d(delta))}", "learning.exploration_rad")
    resp = weight_responses(dmp, steps, step_s)
    # the last kernels sit where the phase (and with it the forcing) vanishes: floor their response at a tenth of
    # the joint's most effective weight so their spread stays finite (they barely move the arm either way)
    floor = np.maximum(0.1 * resp.max(axis=1, keepdims=True), 1e-12)
    sd = delta[:, None] / np.maximum(resp, floor)
    return np.diag((sd**2).reshape(-1))


def make_search(cfg_search: DictConfig, mean: np.ndarray, cov: np.ndarray, seed: int):
    """Instantiate the configured search (``_target_`` ``tactrl.search.MORE`` or ``CMAES``) with the initial
    N(mean, cov) and the run's seed (``search.seed: null``); every option is checked first by
    :func:`tactrl.search.check_search_config`, which names a bad key (``search.epsilon``, ...)."""
    from ..search import check_search_config

    options = OmegaConf.to_container(cfg_search, resolve=True)
    if options.get("_target_") is None:
        raise LearningError("search: the config needs a _target_ (e.g. tactrl.search.MORE)", "search._target_")
    if "seed" in options and options["seed"] is None:  # null -> the run's seed (reproducible)
        options["seed"] = int(seed)
    check_search_config(options, dim=int(np.asarray(mean).size))
    cls = get_class(options.pop("_target_"))
    first, second = list(inspect.signature(cls).parameters)[:2]  # MORE(mean, cov, ...), CMAES(mean, cov_or_sigma, ...)
    return cls(**{first: mean, second: cov}, **options)


def search_fingerprint(search: Any, cfg_search: DictConfig) -> dict:
    """What a resume must agree on about the search: its class and settings."""
    config = getattr(search, "config", None)
    out = {"target": str(cfg_search.get("_target_"))}
    if isinstance(config, dict):
        out.update({k: v for k, v in config.items() if isinstance(v, (int, float, str, bool, type(None), list))})
    else:
        out.update({k: v for k, v in OmegaConf.to_container(cfg_search, resolve=True).items() if k != "_target_"})
    return out


def summarise_episodes(episodes: list[Episode], rewards: np.ndarray, step_s: float, move_s: float) -> dict[str, float]:
    """``reward_mean`` and the flip_demos figures (:func:`tactrl.data.flip_metrics`) averaged over ``episodes``,
    with their standard deviations, and ``success_rate``: the fraction of rollouts that flipped the page (final
    page angle >= ``FLIPPED_DEG``)."""
    rows = [flip_metrics(ep.flip_traces(step_s), move_s) for ep in episodes]
    out: dict[str, float] = {"reward_mean": float(np.mean(rewards)), "reward_std": float(np.std(rewards)),
                             "rollouts": len(episodes)}
    for k in SUMMARY_METRICS:
        v = np.array([r[k] for r in rows])
        out[k] = float(v.mean())
        out[f"{k}_std"] = float(v.std())
    for k in ("max_dpdc_late", "max_delectrode_late"):
        out[k] = float(np.mean([r[k] for r in rows]))
    out["truncated"] = int(sum(ep.truncated for ep in episodes))
    out["success_rate"] = float(np.mean([r["final_page_angle_deg"] >= FLIPPED_DEG for r in rows]))
    out["flipped_deg"] = FLIPPED_DEG
    return out


def config_dataclass(cls, values: Any, key: str):
    """``cls(**values)`` for a config node at ``key`` (e.g. ``DMPParams`` at ``dmp``): a value the class rejects
    becomes a :class:`LearningError` naming the config key (``dmp.n_kernels``), not the class field."""
    if isinstance(values, DictConfig):
        values = OmegaConf.to_container(values, resolve=True)
    values = {k: (tuple(v) if isinstance(v, list) else v) for k, v in dict(values).items()}
    try:
        return cls(**values)
    except (TypeError, ValueError) as err:
        message = str(err).replace(f"{cls.__name__}.", f"{key}.")
        field = next((f"{key}.{k}" for k in values if f"{key}.{k} " in message), key)
        raise LearningError(f"config {message}", field) from err


def check_positive_int(value: Any, key: str, minimum: int = 1) -> int:
    """``int(value)``, or a :class:`LearningError` naming ``key`` when it is below ``minimum`` or not an integer."""
    if isinstance(value, bool) or int(value) != value or int(value) < minimum:
        raise LearningError(f"{key} must be an integer >= {minimum}, got {value!r}", key)
    return int(value)


def check_choice(value: str, allowed: tuple[str, ...], key: str) -> str:
    if value not in allowed:
        raise LearningError(f"{key} must be one of {list(allowed)}, got {value!r}", key)
    return value


def open_recorder(cfg: DictConfig, run, env, page: str, sensor_seed: int, default_file: str):
    """``recordings/<stem>_<page>.mcap`` for ``recorder=mcap`` (every rollout an episode, its reset seed in
    ``("meta","episode_seed")``; the embedded config names the env as built, page and sensor seed), else None. A
    resumed run records into a new numbered file, so the rollouts after the interrupted run's last checkpoint
    appear in both files (same episode seeds)."""
    rc = cfg.get("recorder")
    if rc is None or rc.kind == "off":
        return None
    stem = Path(str(rc.get("file") or default_file))
    config = OmegaConf.to_container(cfg, resolve=True)
    config["env"].update(page=page, seed=int(sensor_seed))
    return open_configured_recorder(rc, run.recordings, file=f"{stem.stem}_{page}{stem.suffix or '.mcap'}",
                                    config=config, params=env.params_dict(), env=env)
