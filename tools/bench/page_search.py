"""Policy search on the page task (issue 9, page half): reward vs rollouts of MORE and CMA-ES on nominal learning
(§2.5.2), same budget, same seeds, same start; page rollouts per minute, serial and parallel.

    python tools/bench/page_search.py --only rates [--rollouts 6]
    python tools/bench/page_search.py --only search --page large --budget 240 --seeds 0 1 2
    python tools/bench/policy_search.py --import page_search --functions page_flip --dims 30 --budget-per-dim 8

Figures (one JSON line per measurement, DESIGN §8; never asserts):

* ``page_rollouts_per_minute``: whole 6 s flip rollouts of the warping DMP per wall minute — ``serial``
  (``env.rollout`` with :class:`tactrl.primitives.DMPPolicy`, the step-by-step path), ``serial_fast``
  (``PageFlipEnv.rollout_targets``, when the env has it) and ``parallel`` (``PageFlipRolloutPool`` with
  ``--workers`` processes, when it exists); the serial path is the reference measured in the same run.
* ``page_reward_vs_rollouts``: per (algorithm, seed): the nominal reward (eq. 2.15) per batch of 10 rollouts
  (mean, std) along a search of ``--budget`` rollouts from the warping demonstration's DMP (the flip_nominal
  start: same theta0, same initial covariance, same rollout seeds), and the final batch's mean.
* ``page_reward_vs_rollouts_summary``: per algorithm, the median over seeds of the final batch mean reward,
  with CMA-ES as the reference and the ratio of the penalties (MORE / CMA-ES; < 1: MORE ends better).

Importing this module registers the objective ``page_flip`` with ``policy_search.py`` (when that script is on
the path), so its test-function runner drives the page task too.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[2]


def emit(row: dict) -> dict:
    print(json.dumps(row), flush=True)
    return row


def page_setup(page: str = "large", sensor_seed: int = 0, episode_steps: int | None = None):
    """The flip_nominal start: env, warping DMP, reward weights, theta0, initial covariance (from conf/)."""
    from hydra import compose, initialize_config_dir
    from hydra.utils import instantiate

    from tactrl.config import register_configs
    from tactrl.learning._common import exploration_cov
    from tactrl.learning._nominal import demo_dmp, reward_weights

    register_configs()
    overrides = [f"page={page}"] + ([f"env.world.episode_steps={episode_steps}"] if episode_steps else [])
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3", job_name="page_search"):
        cfg = compose(config_name="flip_nominal", overrides=overrides)
    env = instantiate(cfg.env, page=page, seed=sensor_seed, _convert_="object")
    dmp, _ = demo_dmp(cfg, env)
    steps, step_s = int(env.world.episode_steps), float(env.world.step_s)
    cov0 = exploration_cov(dmp, steps, step_s, list(cfg.learning.exploration_rad))
    return cfg, env, dmp, reward_weights(cfg, page), cov0


def bench_rates(rollouts: int, workers: int, page: str) -> list[dict]:
    from tactrl.learning import run_episode
    from tactrl.primitives import DMPPolicy

    cfg, env, dmp, _, _ = page_setup(page)
    steps, step_s = int(env.world.episode_steps), float(env.world.step_s)
    targets, _ = dmp.targets(steps, step_s)
    rows = []
    t0 = time.perf_counter()
    for i in range(rollouts):
        run_episode(env, DMPPolicy.from_targets(targets, step_s), steps, reset_seed=i)
    serial = rollouts / (time.perf_counter() - t0) * 60
    rows.append(emit({"figure": "page_rollouts_per_minute", "path": "serial", "value": serial,
                      "unit": "rollouts/min", "rollout_s": steps * step_s, "rollouts": rollouts,
                      "realtime_factor": serial * steps * step_s / 60}))
    if hasattr(env, "rollout_targets"):
        t0 = time.perf_counter()
        for i in range(rollouts):
            env.rollout_targets(targets, reset_seed=i)
        fast = rollouts / (time.perf_counter() - t0) * 60
        rows.append(emit({"figure": "page_rollouts_per_minute", "path": "serial_fast", "value": fast,
                          "unit": "rollouts/min", "reference": "serial", "reference_value": serial,
                          "ratio": fast / serial}))
    env.close()
    try:
        from tactrl.envs import PageFlipRolloutPool
    except ImportError:
        rows.append(emit({"figure": "page_rollouts_per_minute", "path": "parallel", "value": None,
                          "note": "tactrl.envs.PageFlipRolloutPool is not available in this tree"}))
        return rows
    with PageFlipRolloutPool({"page": page, "seed": 0}, workers=workers) as pool:
        pool.rollout_targets([targets] * workers)  # start the workers (imports, model compile) outside the timing
        t0 = time.perf_counter()
        pool.rollout_targets([targets] * rollouts)
        par = rollouts / (time.perf_counter() - t0) * 60
    rows.append(emit({"figure": "page_rollouts_per_minute", "path": "parallel", "workers": workers, "value": par,
                      "unit": "rollouts/min", "reference": "serial", "reference_value": serial, "ratio": par / serial}))
    return rows


def bench_search(page: str, budget: int, seeds: list[int], algorithms: list[str], batch: int = 10) -> list[dict]:
    from tactrl.learning import EpisodicSearch, NominalEvaluator, Schedule
    from tactrl.search import CMAES, MORE

    rows, finals = [], {a: [] for a in algorithms}
    for seed in seeds:
        for alg in algorithms:
            cfg, env, dmp, weights, cov0 = page_setup(page)
            search = MORE(dmp.theta, cov0, seed=seed) if alg == "more" else CMAES(dmp.theta, cov0, seed=seed)
            evaluator = NominalEvaluator(env, dmp, int(env.world.episode_steps), weights, seed)
            tmp = ROOT / "outputs" / "bench" / f"page_search_{alg}_{seed}.pt"
            tmp.unlink(missing_ok=True)
            t0 = time.perf_counter()
            h = EpisodicSearch(search, evaluator, Schedule(budget), tmp, {}, progress=False).run()
            wall = time.perf_counter() - t0
            tmp.unlink(missing_ok=True)
            env.close()
            curve = h.learning_curve(batch)
            finals[alg].append(curve[-1]["mean"])
            rows.append(emit({"figure": "page_reward_vs_rollouts", "page": page, "algorithm": alg, "seed": seed,
                              "budget": budget, "unit": "nominal reward (eq. 2.15, higher is better)",
                              "curve": curve, "final_batch_mean": curve[-1]["mean"], "wall_s": round(wall, 1),
                              "updates": len(h.updates)}))
    ref = float(np.median(finals["cmaes"])) if "cmaes" in finals else math.nan
    for alg in algorithms:
        med = float(np.median(finals[alg]))
        rows.append(emit({"figure": "page_reward_vs_rollouts_summary", "page": page, "algorithm": alg,
                          "budget": budget, "seeds": seeds, "median_final_batch_mean": med, "finals": finals[alg],
                          "reference": "cmaes", "reference_value": ref,
                          "ratio_of_penalties": med / ref if ref and ref < 0 else math.nan}))
    return rows


def _register() -> None:
    """Offer the page task to tools/bench/policy_search.py's runner (objective ``page_flip``, D = 30)."""
    try:
        import policy_search  # the search half's benchmark, when run from tools/bench
    except ImportError:
        return

    @policy_search.register_objective("page_flip")
    def page_flip(dim: int, seed: int):
        cfg, env, dmp, weights, cov0 = page_setup("large")
        if dim != dmp.theta.size:
            raise ValueError(f"page_flip is {dmp.theta.size}-D (3 joints x 10 kernels), got --dims {dim}")
        from tactrl.learning import NominalEvaluator

        ev = NominalEvaluator(env, dmp, int(env.world.episode_steps), weights, seed)
        count = {"n": 0}

        def reward(x: np.ndarray) -> np.ndarray:
            r, _, _, _ = ev(np.atleast_2d(x), count["n"])
            count["n"] += len(r)
            return np.asarray(r)

        return policy_search.Objective("page_flip", dim, reward, dmp.theta, cov0, cheap_mean=False, close=env.close)


_register()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", choices=["rates", "search"], nargs="*", default=None)
    ap.add_argument("--page", default="large", choices=["small", "large"])
    ap.add_argument("--rollouts", type=int, default=6, help="rollouts per rate measurement")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--budget", type=int, default=240, help="rollouts per search (§2.5.2 large page: 240)")
    ap.add_argument("--seeds", type=int, nargs="*", default=[0, 1, 2])
    ap.add_argument("--algorithms", nargs="*", default=["more", "cmaes"], choices=["more", "cmaes"])
    args = ap.parse_args()
    torch.set_num_threads(1)
    only = set(args.only or ["rates", "search"])
    if "rates" in only:
        bench_rates(args.rollouts, args.workers, args.page)
    if "search" in only:
        bench_search(args.page, args.budget, args.seeds, args.algorithms)


if __name__ == "__main__":
    main()
