"""The flip_nominal job (dissertation §2.4.4, §2.5.2): from a warping demonstration's DMP, policy search under the
tactile + binder reward (eq. 2.15–2.20) learns a nominal page flip for one page size.

theta -> the 30 DMP weights (3 joints x 10 kernels, joint-major); the start is the env's home pose, the goal the
demonstration's end (fixed: learning shapes the path, the page always ends flipped). Rollouts are open loop:
the whole joint-target trajectory of a sample is computed at once (:meth:`tactrl.primitives.DMP.targets`) and
played by the env's one-call path (:meth:`tactrl.envs.PageFlipEnv.rollout_targets`, bit-identical to stepping
it with :class:`~tactrl.primitives.DMPPolicy`), or ``learning.workers`` at a time in worker processes
(:class:`tactrl.envs.PageFlipRolloutPool`, the same rollouts for the same seeds).

The first and the last policy are each evaluated by ``eval_rollouts`` rollouts of their mean (the DMP the
search would deploy; the same reset seeds for both, so before/after differ only by the policy). The world's
physics is deterministic, so those rollouts differ only in sensor noise: the binder displacement of one policy
has (near) zero spread in simulation, unlike table 2.1's.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from ..envs import PageFlipRolloutPool
from ..primitives import DMP, DMPParams, DMPPolicy, DemoParams, make_demonstrations
from ..rewards import FeatureMoments, NominalRewardWeights, nominal_reward, tared_features
from ..runs import RunDir, guard_run_folder
from ._common import (EVAL_STREAM, FLIPPED_DEG, LEARNING_STREAM, check_budget, check_choice, check_positive_int,
                      config_dataclass, exploration_cov, make_search, open_recorder, rollout_seed, rollout_budget,
                      search_fingerprint, summarise_episodes)
from ._episodes import Episode, episode_from_rollout, run_episode
from ._errors import LearningError
from ._loop import EpisodicSearch, Schedule
from ._skill import save_traces, write_skill

log = logging.getLogger(__name__)

PAGES = ("small", "large")
PAPER_UPDATES = {"small": 25, "large": 41}  # §2.5.2 / fig. 2.5: 25 (small) and 41 (large) policy updates


class NominalEvaluator:
    """Rolls out DMP weight samples ``[n, 30]`` and scores them by eq. 2.15; accumulates the tared tuft features
    of every rollout (the normalisation data of §2.4.6) — its state is checkpointed with the search."""

    def __init__(self, env, dmp: DMP, steps: int, weights: NominalRewardWeights, seed: int, recorder=None,
                 pool=None) -> None:
        self.env, self.dmp, self.steps, self.weights, self.seed = env, dmp, int(steps), weights, int(seed)
        self.step_s = float(env.world.step_s)
        self.recorder, self.pool = recorder, pool
        self.moments = FeatureMoments()

    def _play(self, targets: list[np.ndarray], clipped: list[int], seeds: list[int]) -> list[Episode]:
        """Open-loop rollouts of whole target trajectories: in the pool's worker processes when there is one, else
        through the env's one-call path (``PageFlipEnv.rollout_targets``, bit-identical to ``env.rollout``), else
        step by step with :class:`~tactrl.primitives.DMPPolicy`."""
        if self.pool is None and not hasattr(self.env, "rollout_targets"):
            return [run_episode(self.env, DMPPolicy.from_targets(q, self.step_s, c), self.steps, s, self.recorder)
                    for q, c, s in zip(targets, clipped, seeds)]
        t0 = time.perf_counter()
        if self.pool is not None:
            tds = self.pool.rollout_targets(targets, reset_seeds=seeds)
        else:
            tds = [self.env.rollout_targets(q, reset_seed=s) for q, s in zip(targets, seeds)]
        wall = (time.perf_counter() - t0) / max(len(tds), 1)
        episodes = []
        for td, c, s in zip(tds, clipped, seeds):
            if self.recorder is not None:
                self.recorder.write(td)
                self.recorder.end_episode()
            episodes.append(episode_from_rollout(td, self.steps, s, wall, self.step_s, clipped=c))
        return episodes

    def rollouts(self, thetas: np.ndarray, seeds: list[int], accumulate: bool) -> tuple[list[Episode], Any]:
        thetas = np.atleast_2d(np.asarray(thetas, dtype=np.float64))
        w = thetas.reshape(thetas.shape[0], *self.dmp.weights.shape)
        targets, _ = self.dmp.targets(self.steps, self.step_s, weights=w)
        clipped = [self.dmp.clip(q) for q in targets]
        episodes = self._play([q for q, _ in clipped], [c for _, c in clipped], list(seeds))
        if accumulate:
            for ep in episodes:
                self.moments.add(tared_features(ep.pdc, ep.electrodes))
        stack = lambda name: np.stack([getattr(ep, name) for ep in episodes])  # noqa: E731
        reward = nominal_reward(stack("pdc"), stack("electrodes"), stack("binder_yz"), self.weights)
        return episodes, reward

    def __call__(self, samples: np.ndarray, first: int):
        seeds = [rollout_seed(self.seed, LEARNING_STREAM, first + i) for i in range(len(samples))]
        episodes, r = self.rollouts(samples, seeds, accumulate=True)
        records = []
        for i, ep in enumerate(episodes):
            records.append({"pdc": float(r.pdc[i]), "electrode": float(r.electrode[i]), "markers": float(r.markers[i]),
                            "binder_mm": float(r.binder_mm[i]), "gamma": float(r.gamma[i].sum()),
                            "lambda": float(r.lam[i].sum()), "final_page_angle_deg": float(np.degrees(ep.page_angle[-1])),
                            "flipped": float(np.degrees(ep.page_angle[-1]) >= FLIPPED_DEG),
                            "clipped": float(ep.clipped), "truncated": float(ep.truncated)})
        return r.total, records, sum(ep.sim_s for ep in episodes), sum(ep.wall_s for ep in episodes)

    def state_dict(self) -> dict:
        return {"moments": self.moments.state_dict()}

    def load_state_dict(self, d: dict) -> None:
        self.moments = FeatureMoments.from_state_dict(d["moments"])


def reward_weights(cfg: DictConfig, page: str) -> NominalRewardWeights:
    """The eq. 2.15 weights of ``reward.<page>`` (a bad value fails naming ``reward.<page>.<name>``)."""
    w = cfg.reward[page]
    try:
        return NominalRewardWeights(alpha=float(w.alpha), sigma=float(w.sigma), lam=float(w.lam),
                                    phi_hz=float(cfg.reward.phi_hz))
    except ValueError as err:
        what = getattr(err, "what", None)
        key = "reward.phi_hz" if what == "phi_hz" else f"reward.{page}.{what}"
        raise LearningError(f"{key}: {err}", key) from err


def demo_dmp(cfg: DictConfig, env) -> tuple[DMP, Any]:
    """The demonstration of ``cfg.demo`` on ``env``'s page and its fitted DMP (eq. 2.6; tau = the movement's
    duration, goal = its end, joint limits = the arm's)."""
    demo_params = config_dataclass(DemoParams, cfg.demo.params, "demo.params")
    params = config_dataclass(DMPParams, cfg.dmp, "dmp")
    demo = make_demonstrations(str(cfg.demo.family), 1, env.geometry, env.arm, seed=int(cfg.demo.seed),
                               params=demo_params)[0]
    dmp = DMP.fit(demo.t_s, demo.joints, tau_s=demo.move_s, params=params, limits=env.arm.limits)
    return dmp.with_start(env.home_joints), demo


def flip_nominal_run(cfg: DictConfig, run_dir: str | Path) -> dict[str, Any]:
    """Run the flip_nominal recipe in ``run_dir``; returns (and writes) ``summary.json``."""
    from ..viz import plot_learning_curves, plot_nominal_before_after

    from ..config import instantiate_env, validate_seed

    validate_seed(cfg, "seed")
    validate_seed(cfg, "sensor_seed")
    run = RunDir(run_dir)
    guard_run_folder(run.root, "flip_nominal", {"checkpoints", "metrics", "plots", "recordings", "summary.json", "skill.json", "traces"}, ["search.pt"], bool(cfg.resume))
    page = check_choice(str(cfg.page), PAGES, "page")
    check_choice(str(cfg.demo.family), ("semi_circular", "warping", "aggressive"), "demo.family")
    lc = cfg.learning
    total = rollout_budget(lc.rollouts, PAPER_UPDATES[page])
    check_budget(total, cfg.search)
    for key in ("eval_rollouts", "batch", "workers"):
        check_positive_int(lc[key], f"learning.{key}")
    weights = reward_weights(cfg, page)
    config_dataclass(DMPParams, cfg.dmp, "dmp")  # checked before the env is built
    config_dataclass(DemoParams, cfg.demo.params, "demo.params")
    env = instantiate_env(cfg.env, page=page, seed=int(cfg.sensor_seed))
    recorder = pool = None
    try:
        steps = int(env.world.episode_steps)
        step_s = float(env.world.step_s)
        dmp, demo = demo_dmp(cfg, env)
        theta0 = dmp.theta
        cov0 = exploration_cov(dmp, steps, step_s, list(lc.exploration_rad))
        search = make_search(cfg.search, theta0, cov0, int(cfg.seed))
        recorder = open_recorder(cfg, run, env, page, int(cfg.sensor_seed), "flip_nominal.mcap")
        if int(lc.workers) > 1:  # the same rollouts as in this process, `workers` at a time (tactrl.envs)
            env_kwargs = OmegaConf.to_container(cfg.env, resolve=True)
            env_kwargs.update(page=page, seed=int(cfg.sensor_seed))
            pool = PageFlipRolloutPool(env_kwargs, workers=int(lc.workers))
        evaluator = NominalEvaluator(env, dmp, steps, weights, int(cfg.seed), recorder, pool)
        logger = run.logger(cfg.logger.kind)
        fingerprint = {"recipe": "flip_nominal", "page": page, "seed": int(cfg.seed), "sensor_seed": int(cfg.sensor_seed),
                       "dims": int(theta0.size), "search": search_fingerprint(search, cfg.search),
                       "reward": {"alpha": weights.alpha, "sigma": weights.sigma, "lam": weights.lam},
                       "rollouts": total,
                       "theta0": theta0.tolist(), "steps": steps}
        loop = EpisodicSearch(search, evaluator, Schedule(total),
                              run.checkpoints / "search.pt", fingerprint, state=evaluator, logger=logger,
                              progress=bool(lc.progress), prefix=f"nominal_{page}")
        resumed = loop.restore(bool(cfg.resume))
        t_start = time.perf_counter()
        history = loop.run()
        # the first and the last policy: the mean of the initial and of the final distribution
        eval_seeds = [rollout_seed(int(cfg.seed), EVAL_STREAM, i) for i in range(int(lc.eval_rollouts))]
        ep0, r0 = evaluator.rollouts(theta0[None].repeat(len(eval_seeds), 0), eval_seeds, accumulate=False)
        theta1 = np.asarray(search.mean, dtype=np.float64)
        ep1, r1 = evaluator.rollouts(theta1[None].repeat(len(eval_seeds), 0), eval_seeds, accumulate=False)
        eval_sim = sum(ep.sim_s for ep in ep0 + ep1)
        eval_wall = sum(ep.wall_s for ep in ep0 + ep1)
        learned = dmp.with_theta(theta1)
        initial = summarise_episodes(ep0, r0.total, step_s, dmp.tau_s)
        final = summarise_episodes(ep1, r1.total, step_s, dmp.tau_s)
        for part, r in (("initial", r0), ("final", r1)):
            d = initial if part == "initial" else final
            d.update(reward_pdc=float(r.pdc.mean()), reward_electrode=float(r.electrode.mean()),
                     reward_markers=float(r.markers.mean()))
        for part, eps in (("initial", ep0), ("final", ep1)):
            save_traces(run.root / "traces" / f"{part}.npz", pdc=np.stack([e.pdc for e in eps]),
                        electrodes=np.stack([e.electrodes for e in eps]),
                        binder_yz=np.stack([e.binder_yz for e in eps]),
                        page_angle=np.stack([e.page_angle for e in eps]), pinch=np.stack([e.pinch for e in eps]),
                        joints=np.stack([e.joints for e in eps]))
        goal_pose = env.arm.fk(learned.goal)
        write_skill(run.root, page, int(cfg.sensor_seed), step_s, steps, learned, goal_pose, evaluator.moments,
                    "traces/final.npz", OmegaConf.to_container(cfg, resolve=True))
        sim_s, wall_s = history.sim_s + eval_sim, history.wall_s + eval_wall
        curve = history.learning_curve(int(lc.batch))
        summary: dict[str, Any] = {
            "page": page, "seed": int(cfg.seed), "search": str(cfg.search.get("_target_")), "dims": int(theta0.size),
            "updates": len(history.updates), "rollouts": history.rollouts, "resumed": resumed,
            "learning_curve": curve,
            "reward_components": {k: history.batched(k, int(lc.batch)) for k in ("pdc", "electrode", "markers")},
            "binder_curve_mm": history.batched("binder_mm", int(lc.batch)),
        "success_curve": history.batched("flipped", int(lc.batch)),
            "initial": initial, "final": final,
            "realtime_factor": sim_s / wall_s if wall_s > 0 else float("nan"),
            "sim_seconds": sim_s, "rollout_wall_seconds": wall_s, "wall_seconds": time.perf_counter() - t_start,
            "reward_weights": {"alpha": weights.alpha, "sigma": weights.sigma, "lam": weights.lam,
                               "phi_hz": weights.phi_hz},
            "demo": {"family": str(cfg.demo.family), "seed": int(cfg.demo.seed), "move_s": float(demo.move_s)},
            "dmp": {"tau_s": dmp.tau_s, "goal_rad": dmp.goal.tolist(), "start_rad": dmp.start.tolist(),
                    "goal_pose": goal_pose.tolist()},
            "initial_cov_diag": np.diag(cov0).tolist(),
            "clipped_targets": int(sum(rec["clipped"] for rec in history.records)),
            "truncated_rollouts": int(sum(rec["truncated"] for rec in history.records)),
            "last_update": history.updates[-1] if history.updates else {},
            "skill": str(run.root / "skill.json"),
        }
        if recorder is not None:
            summary["recording"] = str(recorder.path)
        plot_learning_curves(history, run.plots / "learning_curve.png", int(lc.batch),
                             title=f"nominal learning, {page} page ({summary['search'].rsplit('.', 1)[-1]})",
                             components=("pdc", "electrode", "markers"), components_path=run.plots / "reward_components.png")
        plot_nominal_before_after(ep0, ep1, step_s, dmp.tau_s, run.plots, page, env.arm)
        run.write_summary(summary)
        log.info("flip_nominal %s: reward %.3f -> %.3f (mean of %d rollouts), %d rollouts, %.1fx real time -> %s", page,
                 initial["reward_mean"], final["reward_mean"], len(eval_seeds), history.rollouts,
                 summary["realtime_factor"], run.root)
        return summary
    finally:
        if pool is not None:
            pool.close()
        if recorder is not None:
            recorder.close()
        env.close()

