"""What MORE and CMAES share: the read-only state of an ask/tell search and the checkpoint checks."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from . import _validate as check
from ._errors import SearchError


class SearchBase:
    """Ask/tell search over a Gaussian distribution, maximising reward.

    Subclasses set ``_config`` (with ``"algorithm"`` and ``"dim"``), ``_initial_mean [D]``,
    ``_initial_cov [D, D]``, ``_told``, ``_updates`` and ``_history`` (one record per update) and
    implement ``ask``, ``tell``, ``mean``, ``cov``, ``samples_until_update``, ``state_dict`` and
    ``load_state_dict``.
    """

    _STATE_VERSION = 1
    _config: dict[str, Any]
    _initial_mean: np.ndarray
    _initial_cov: np.ndarray
    _seed: int  # the sampler's seed (config["seed"], or drawn from OS entropy when that is None)
    _told: int
    _updates: int
    _history: list[dict[str, Any]]

    @property
    def dim(self) -> int:
        """The parameter dimension D."""
        return self._config["dim"]

    @property
    def config(self) -> dict[str, Any]:
        """Everything that defines the search besides its initial distribution; a resume compares it."""
        return dict(self._config)

    @property
    def n_updates(self) -> int:
        """Updates of the distribution so far (skipped ones included, see their records)."""
        return self._updates

    @property
    def n_told(self) -> int:
        """Samples told so far (rollouts evaluated)."""
        return self._told

    @property
    def last_update(self) -> dict[str, Any] | None:
        """The record of the latest update (see the class docstring), or ``None`` before the first."""
        return dict(self._history[-1]) if self._history else None

    @property
    def history(self) -> list[dict[str, Any]]:
        """Every update's record, oldest first (copies)."""
        return [dict(h) for h in self._history]

    def _state_header(self) -> dict[str, Any]:
        return {"algorithm": self._config["algorithm"], "version": self._STATE_VERSION, "config": self.config,
                "initial_mean": self._initial_mean.copy(), "initial_cov": self._initial_cov.copy(),
                "seed_used": self._seed, "told": self._told, "updates": self._updates, "history": self.history}

    def _check_state(self, state: Mapping[str, Any]) -> None:
        """Fail naming the key when ``state`` is not this search's checkpoint (algorithm, version,
        config, initial distribution); nothing is changed."""
        algorithm = self._config["algorithm"]
        if not isinstance(state, Mapping) or state.get("algorithm") != algorithm:
            got = state.get("algorithm") if isinstance(state, Mapping) else type(state).__name__
            raise SearchError(f"expected a {algorithm} checkpoint, got {got!r}", key="algorithm")
        if state.get("version") != self._STATE_VERSION:
            raise SearchError(f"expected checkpoint version {self._STATE_VERSION}, got {state.get('version')!r}",
                              key="version")
        check.compare_config(state["config"], self._config)
        check.close_array(state["initial_mean"], self._initial_mean, "initial_mean")
        check.close_array(state["initial_cov"], self._initial_cov, "initial_cov")

    def _load_header(self, state: Mapping[str, Any]) -> None:
        self._seed = int(state["seed_used"])
        self._told, self._updates = int(state["told"]), int(state["updates"])
        self._history = [dict(h) for h in state["history"]]

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(dim={self.dim}, updates={self._updates}, told={self._told},"
                f" config={self._config})")
