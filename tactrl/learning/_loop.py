"""The episodic policy-search loop shared by nominal learning and adaptation: ask -> roll out -> tell, on
§2.5.2's schedule, with an atomic checkpoint after every update and exact resume.

Schedule (§2.5.2): a pool of rollouts from the initial distribution, then an update every few new rollouts,
until ``total`` rollouts. The search keeps its own pool and schedule (``tactrl.search.MORE``: 40, then 5;
``CMAES``: a generation of ``popsize``): each round asks it for ``samples_until_update()`` samples, rolls them
out and tells it the rewards, so MORE and CMA-ES spend the same rollout budget; a search without that method is
told ``Schedule.initial``, then ``Schedule.per_update`` at a time.

Resume: ``checkpoints/search.pt`` holds the search's ``state_dict`` (its RNG included), the loop's history and
the evaluator's state, written atomically after every tell. A run resumed from it asks for the same samples and
rolls them out with the same reset seeds (seeds are a function of the rollout index), so it ends exactly where
an uninterrupted run ends. A resume whose ``config`` (search kind and settings, problem dimensions, reward,
schedule) differs from the checkpoint's fails naming the first mismatching key.
"""

from __future__ import annotations

import io
import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch
from tqdm.auto import tqdm

from ..runs import atomic_write_bytes
from ._errors import LearningError

log = logging.getLogger(__name__)


class Search(Protocol):
    """What the loop needs of a search (``tactrl.search.MORE`` / ``CMAES``)."""

    mean: np.ndarray
    cov: np.ndarray

    def ask(self, n: int) -> np.ndarray: ...
    def tell(self, samples: np.ndarray, rewards: np.ndarray) -> Any: ...
    def state_dict(self) -> dict: ...
    def load_state_dict(self, d: dict) -> Any: ...


@dataclass
class Schedule:
    """``total`` rollouts in all; the batches a search without a schedule of its own is told: ``initial``, then
    ``per_update`` at a time (§2.5.2's pool of 40, then 5)."""

    total: int
    initial: int = 40
    per_update: int = 5

    def __post_init__(self) -> None:
        if self.initial < 1 or self.per_update < 1 or self.total < 1:
            raise LearningError(f"schedule: need total, initial and per_update >= 1, got total {self.total}, initial "
                                f"{self.initial}, per_update {self.per_update}", "schedule")


@dataclass
class History:
    """Every rollout of the search in order: samples ``[N, D]``, rewards ``[N]``, per-rollout records, and the
    search distribution (mean, cov diagonal) after each update."""

    samples: list[np.ndarray] = field(default_factory=list)
    rewards: list[float] = field(default_factory=list)
    records: list[dict[str, float]] = field(default_factory=list)
    means: list[np.ndarray] = field(default_factory=list)
    cov_diags: list[np.ndarray] = field(default_factory=list)
    updates: list[dict[str, float]] = field(default_factory=list)
    sim_s: float = 0.0
    wall_s: float = 0.0

    @property
    def rollouts(self) -> int:
        return len(self.rewards)

    def learning_curve(self, batch: int = 10) -> list[dict[str, float]]:
        """Mean and std of the reward per batch of ``batch`` consecutive rollouts (fig. 2.5): ``rollouts`` is the
        count at the batch's end."""
        r = np.asarray(self.rewards, dtype=np.float64)
        out = []
        for end in range(batch, len(r) + 1, batch):
            x = r[end - batch: end]
            out.append({"rollouts": int(end), "mean": float(x.mean()), "std": float(x.std())})
        return out

    def batched(self, key: str, batch: int = 10) -> list[dict[str, float]]:
        """Like :meth:`learning_curve` for a per-rollout record ``key`` (reward components, fig. 2.6)."""
        x = np.asarray([rec[key] for rec in self.records], dtype=np.float64)
        return [{"rollouts": int(end), "mean": float(x[end - batch: end].mean()), "std": float(x[end - batch: end].std())}
                for end in range(batch, len(x) + 1, batch)]

    def state_dict(self) -> dict:
        return {k: getattr(self, k) for k in ("samples", "rewards", "records", "means", "cov_diags", "updates",
                                              "sim_s", "wall_s")}

    @classmethod
    def from_state_dict(cls, d: dict) -> "History":
        return cls(**d)


Evaluate = Callable[[np.ndarray, int], tuple[np.ndarray, list[dict[str, float]], float, float]]


def check_same_config(saved: dict, current: dict, where: str = "config") -> None:
    """A :class:`LearningError` naming the first key whose value differs (nested mappings by dotted path)."""
    for key in sorted(set(saved) | set(current)):
        a, b = saved.get(key, "<missing>"), current.get(key, "<missing>")
        path = f"{where}.{key}"
        if isinstance(a, dict) and isinstance(b, dict):
            check_same_config(a, b, path)
        elif _norm(a) != _norm(b):
            raise LearningError(f"resume: the checkpoint was made with {path} = {a!r}, this run has {b!r}; resume "
                                "with the same settings or start a new run folder", path)


def _norm(x):
    if isinstance(x, (list, tuple)):
        return [_norm(v) for v in x]
    if isinstance(x, np.ndarray):
        return _norm(x.tolist())
    if isinstance(x, float):
        return round(x, 12)
    return x


class EpisodicSearch:
    """Drive ``search`` with ``evaluate(samples [n, D], first_index) -> (rewards [n], records, sim_s, wall_s)``.

    ``state`` is an object with ``state_dict()`` / ``load_state_dict(d)`` saved with the checkpoint (the
    evaluator's accumulators); ``config`` is what a resume must agree on.
    """

    def __init__(self, search: Search, evaluate: Evaluate, schedule: Schedule, checkpoint: Path, config: dict,
                 state: Any | None = None, logger: Any | None = None, progress: bool = True, prefix: str = "search",
                 on_update: Callable[[History], None] | None = None) -> None:
        self.search, self.evaluate, self.schedule = search, evaluate, schedule
        self.checkpoint, self.config, self.state = Path(checkpoint), config, state
        self.logger, self.progress, self.prefix, self.on_update = logger, progress, prefix, on_update
        self.history = History()

    # ------------------------------------------------------------------ checkpoint
    def save(self) -> Path:
        payload = {"config": self.config, "search": self.search.state_dict(), "history": self.history.state_dict(),
                   "state": None if self.state is None else self.state.state_dict()}
        buf = io.BytesIO()
        torch.save(payload, buf)
        return atomic_write_bytes(self.checkpoint, buf.getvalue())

    def restore(self, resume: bool) -> bool:
        """Load the checkpoint when ``resume`` (True if one was loaded); a checkpoint without ``resume`` is an error
        (the run folder already holds a search)."""
        if not self.checkpoint.is_file():
            if resume:
                log.warning("resume=true but %s holds no checkpoint: starting from scratch", self.checkpoint)
            return False
        if not resume:
            raise FileExistsError(f"{self.checkpoint} already holds a search: pass resume=true to continue this run, "
                                  "or run in a new folder")
        payload = load_checkpoint(self.checkpoint)
        check_same_config(payload["config"], self.config)
        self.search.load_state_dict(payload["search"])
        self.history = History.from_state_dict(payload["history"])
        if self.state is not None and payload.get("state") is not None:
            self.state.load_state_dict(payload["state"])
        log.info("resuming %s at rollout %d of %d", self.checkpoint, self.history.rollouts, self.schedule.total)
        return True

    # ------------------------------------------------------------------ loop
    def _batch_size(self) -> int:
        """Samples for the next tell: what the search's own schedule waits for (MORE), its population (CMA-ES),
        else this loop's schedule."""
        until = getattr(self.search, "samples_until_update", None)
        if callable(until):
            return int(until())
        pop = getattr(self.search, "popsize", None)
        if pop:
            return int(pop)
        return self.schedule.initial if self.history.rollouts == 0 else self.schedule.per_update

    def run(self) -> History:
        h, total = self.history, self.schedule.total
        bar = tqdm(total=total, initial=h.rollouts, desc=self.prefix, unit="rollout", disable=not self.progress)
        try:
            while h.rollouts < total:
                n = min(self._batch_size(), total - h.rollouts)
                samples = np.asarray(self.search.ask(n), dtype=np.float64)
                if samples.shape[0] != n:
                    raise LearningError(f"search.ask({n}) returned {samples.shape[0]} samples", "search")
                first = h.rollouts
                rewards, records, sim_s, wall_s = self.evaluate(samples, first)
                rewards = np.asarray(rewards, dtype=np.float64)
                self.search.tell(samples, rewards)
                h.samples.extend(list(samples))
                h.rewards.extend(float(r) for r in rewards)
                h.records.extend(records)
                h.sim_s += float(sim_s)
                h.wall_s += float(wall_s)
                h.means.append(np.asarray(self.search.mean, dtype=np.float64).copy())
                h.cov_diags.append(np.diag(np.asarray(self.search.cov, dtype=np.float64)).copy())
                update = dict(getattr(self.search, "last_update", None) or {})
                h.updates.append({k: float(v) for k, v in update.items() if _is_number(v)})
                self._log(first, rewards, records, h.updates[-1])
                self.save()
                if self.on_update is not None:
                    self.on_update(h)
                bar.update(n)
                bar.set_postfix(reward=f"{rewards.mean():.3g}")
        finally:
            bar.close()
        return h

    def _log(self, first: int, rewards: np.ndarray, records: list[dict[str, float]], update: dict) -> None:
        if self.logger is None:
            return
        for i, (r, rec) in enumerate(zip(rewards, records)):
            step = first + i
            self.logger.log_scalar(f"{self.prefix}/reward", float(r), step=step)
            for k, v in rec.items():
                if _is_number(v):
                    self.logger.log_scalar(f"{self.prefix}/{k}", float(v), step=step)
        step = first + len(rewards)
        self.logger.log_scalar(f"{self.prefix}/batch_reward_mean", float(rewards.mean()), step=step)
        for k, v in update.items():
            self.logger.log_scalar(f"{self.prefix}/update/{k}", float(v), step=step)


def _is_number(v) -> bool:
    return isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool) and np.isfinite(v)


def load_checkpoint(path: Path) -> dict:
    """A checkpoint this package wrote (numpy arrays inside, hence ``weights_only=False``)."""
    try:
        return torch.load(path, map_location="cpu", weights_only=False)
    except Exception as err:  # noqa: BLE001 - say which file
        raise LearningError(f"{path}: not a readable search checkpoint ({err})", str(path)) from err
