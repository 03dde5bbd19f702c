"""CMA-ES (pycma) behind MORE's ask/tell interface: the baseline for the page task and the benchmarks.

pycma minimises; here ``tell`` takes rewards (maximised) and hands pycma their negatives. pycma runs
in the whitened coordinates of the initial distribution, θ = μ₀ + L₀z with Σ₀ = L₀L₀ᵀ (pycma's x0 = 0,
σ₀ = 1), so a full initial covariance is honoured exactly (pycma itself takes only σ₀ and per-coordinate
stds). Its Gaussian draws come from this object's own ``numpy.random.Generator`` (pycma's ``randn``
option), never from numpy's global state, so runs with the same seed are identical and a resumed run
continues the same stream.

Generations and batches: pycma updates once per ``popsize`` evaluations. ``ask(n)`` hands out
candidates of the current generation (drawing the next generation when they run out); ``tell``
buffers told samples and updates pycma each time a full generation of ``popsize`` has been told, so
callers may ask and tell in any batch size (e.g. the page task's 5 rollouts at a time).
"""

from __future__ import annotations

import math
import pickle
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from . import _validate as check
from ._base import SearchBase
from ._gaussian import as_float64, check_mean_cov, entropy_of_chol, gaussian_kl
from ._threads import single_blas_thread


class _GeneratorRandn:
    """pycma's ``randn(*shape)`` drawn from one ``numpy.random.Generator`` (picklable with its state)."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.Generator(np.random.PCG64(seed))

    def __call__(self, *shape: int) -> np.ndarray:
        return self.rng.standard_normal(shape)


def cmaes_config(*, dim: int, popsize: Any = None, seed: Any = None) -> dict[str, Any]:
    """The checked ``config`` mapping of a :class:`CMAES` (``popsize=None``: pycma's 4 + ⌊3 ln D⌋)."""
    d = check.integer(dim, "dim", low=1)
    lam = 4 + int(3 * math.log(d)) if popsize is None else check.integer(popsize, "popsize", low=2)
    return {"algorithm": "CMAES", "dim": d, "popsize": lam, "seed": check.seed(seed)}


class CMAES(SearchBase):
    """CMA-ES search distribution, ask/tell, maximising reward (same interface as :class:`MORE`).

    Args:
        mean: initial mean ``[D]``.
        cov_or_sigma: initial covariance ``[D, D]`` (symmetric positive definite) or a step size σ > 0
            (covariance σ²I).
        popsize: samples per pycma generation (``None``: 4 + ⌊3 ln D⌋).
        seed: seed of the sampler (``None``: drawn from OS entropy, kept in the checkpoint as
            ``seed_used``; a search made with ``seed=None`` resumes any checkpoint's random state).

    Records (``last_update``, ``history``): ``update``, ``evaluations``, ``kl``, ``entropy_change``,
    ``entropy``, ``sigma``, ``reward_mean``, ``reward_std``, ``reward_max``, ``update_ms``, and
    ``eta``/``omega``/``r2``/``loo_r2`` as NaN (MORE's keys, so one logger serves both).
    """

    def __init__(self, mean: Any, cov_or_sigma: Any, *, popsize: int | None = None, seed: int | None = None) -> None:
        import cma  # the dependency is declared; imported here so MORE users never pay for it

        mu = as_float64(mean, "mean")
        c = as_float64(cov_or_sigma, "cov_or_sigma")
        if c.ndim == 0:
            sigma = check.real(float(c), "cov_or_sigma", low=0.0, low_open=True)
            c = sigma * sigma * np.eye(mu.size if mu.ndim == 1 else 1)
        mu, cov0, chol0 = check_mean_cov(mu, c)
        self._config = cmaes_config(dim=mu.size, popsize=popsize, seed=seed)
        self._seed = check.draw_seed(self._config["seed"])
        self._initial_mean, self._initial_cov, self._chol0 = mu, cov0, chol0
        opts = {
            "popsize": self._config["popsize"],
            "randn": _GeneratorRandn(self._seed),
            "seed": math.nan,  # NaN: pycma skips its seeding of numpy's global RNG (randn is ours)
            "verbose": -9, "verb_disp": 0, "verb_log": 0, "verb_filenameprefix": "",
            "tolfun": 0.0, "tolfunhist": 0.0, "tolx": 0.0, "tolstagnation": 2**62, "maxiter": math.inf,
        }
        self._es = cma.CMAEvolutionStrategy(np.zeros(mu.size), 1.0, opts)
        self._queue = np.empty((0, mu.size))  # asked-for candidates not yet handed out (z coordinates)
        self._buf_z = np.empty((0, mu.size))  # told samples awaiting a full generation
        self._buf_r = np.empty(0)
        self._need_ask = False  # pycma allows one tell per ask
        self._told = 0
        self._updates = 0
        self._history: list[dict[str, Any]] = []

    # ---- distribution -------------------------------------------------------------------------
    def _z_cov(self) -> np.ndarray:
        es = self._es
        scaling = getattr(es.sigma_vec, "scaling", es.sigma_vec)
        s = np.broadcast_to(np.asarray(scaling, float), (self.dim,))
        c = np.asarray(es.sm.covariance_matrix, float)
        return es.sigma**2 * (s[:, None] * c * s[None, :])

    @property
    def mean(self) -> np.ndarray:
        """Current mean ``[D]`` (pycma's mean mapped back from whitened coordinates)."""
        return self._initial_mean + self._chol0 @ np.asarray(self._es.mean, float)

    @property
    def cov(self) -> np.ndarray:
        """Current covariance ``[D, D]`` = L₀ σ² C L₀ᵀ."""
        c = self._chol0 @ self._z_cov() @ self._chol0.T
        return 0.5 * (c + c.T)

    @property
    def popsize(self) -> int:
        return self._config["popsize"]

    def samples_until_update(self) -> int:
        """Samples still to be told before pycma's next generation update."""
        return self.popsize - self._buf_r.size

    # ---- ask / tell ---------------------------------------------------------------------------
    @single_blas_thread
    def ask(self, n: int | None = None) -> np.ndarray:
        """``n`` candidates ``[n, D]`` float64 (``None``: :meth:`samples_until_update`)."""
        n = self.samples_until_update() if n is None else check.integer(n, "n", low=1)
        while self._queue.shape[0] < n:
            self._queue = np.concatenate([self._queue, np.asarray(self._es.ask(), float)])
            self._need_ask = False
        z, self._queue = self._queue[:n], self._queue[n:]
        return self._initial_mean[None, :] + z @ self._chol0.T

    @single_blas_thread
    def tell(self, samples: Any, rewards: Any) -> dict[str, Any] | None:
        """Add evaluated ``samples [n, D]`` with ``rewards [n]`` (higher is better); run pycma's update
        for each full generation told and return the last update's record (else ``None``)."""
        x, r = check.batch(samples, rewards, self.dim)
        z = np.linalg.solve(self._chol0, (x - self._initial_mean).T).T
        self._buf_z = np.concatenate([self._buf_z, z])
        self._buf_r = np.concatenate([self._buf_r, r])
        self._told += r.size
        rec = None
        while self._buf_r.size >= self.popsize:
            rec = self._generation()
        return rec

    def _generation(self) -> dict[str, Any]:
        t0 = time.perf_counter()
        lam = self.popsize
        z, r = self._buf_z[:lam], self._buf_r[:lam]
        self._buf_z, self._buf_r = self._buf_z[lam:], self._buf_r[lam:]
        if self._need_ask:  # a second generation told before any new ask: pycma wants an ask first
            self._queue = np.concatenate([self._queue, np.asarray(self._es.ask(), float)])
        mean0, cov0, chol_before = self.mean, self.cov, None
        self._es.tell(list(z), list(-r))
        self._need_ask = True
        self._updates += 1
        mean1, cov1 = self.mean, self.cov
        try:
            chol_before = np.linalg.cholesky(cov0)
            chol_after = np.linalg.cholesky(cov1)
            kl = gaussian_kl(mean1, cov1, mean0, cov0)
            h1 = entropy_of_chol(chol_after)
            dh = h1 - entropy_of_chol(chol_before)
        except np.linalg.LinAlgError:  # pycma's covariance underflowed float64: keep running, report NaN
            kl = h1 = dh = math.nan
        rec = {
            "update": self._updates, "evaluations": self._told - self._buf_r.size, "pool": lam,
            "kl": kl, "entropy_change": dh, "entropy": h1, "sigma": float(self._es.sigma),
            "eta": math.nan, "omega": math.nan, "r2": math.nan, "loo_r2": math.nan,
            "reward_mean": float(r.mean()), "reward_std": float(r.std()), "reward_max": float(r.max()),
            "update_ms": 1e3 * (time.perf_counter() - t0), "skipped": None,
        }
        self._history.append(rec)
        return dict(rec)

    # ---- checkpoints --------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume exactly; pycma's state (its RNG included) as pickled bytes."""
        return {
            **self._state_header(),
            "es": pickle.dumps(self._es), "queue": self._queue.copy(),
            "buffer_z": self._buf_z.copy(), "buffer_rewards": self._buf_r.copy(), "need_ask": self._need_ask,
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Resume from :meth:`state_dict`; fails naming the key when the config or initial distribution
        differs, leaving this search unchanged. The pickled pycma state must come from a trusted file."""
        self._check_state(state)
        es = pickle.loads(state["es"])
        self._es = es
        self._queue = np.array(state["queue"], float).reshape(-1, self.dim)
        self._buf_z = np.array(state["buffer_z"], float).reshape(-1, self.dim)
        self._buf_r = np.array(state["buffer_rewards"], float).reshape(-1)
        self._need_ask = bool(state["need_ask"])
        self._load_header(state)
