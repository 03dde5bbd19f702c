"""The flip_adapt job (dissertation §2.4.5, §2.5.3–2.5.4): a nominal flip learned on one page size adapted to
another by perceptual coupling (eq. 2.21) under the trace-matching reward (eq. 2.22), from touch alone.

Search space theta (joint-major, then channel, then kernel):

- ``goal=known`` (§2.5.3): the coupling weights, 3 joints x C channels x 3 kernels = 36 (apical tuft, C = 4) or
  27 (PCA, C = 3); the goal is the novel page's demonstration's end, in joint space;
- ``goal=learned`` (§2.5.4): those weights + the gripper's goal y-coordinate (m), 37 / 28-D. The goal (y, z)
  becomes joints by IK at a fixed height z and approach direction phi — the nominal's own final z and phi
  (§2.5.4: "the z-coordinate of the goal position will be constant") — and y starts at the nominal's final y.
  Sampled y are clamped into the interval the arm reaches at that (z, phi) within its joint limits (counted as
  ``goal_clamped``), so no rollout asks for an unreachable goal.

The DMP keeps the nominal's weights; it starts at the novel page's home pose (where the gripper holds that page).
The initial distribution: coupling weights zero (§2.5.3), each with sd ``alpha_y beta_y coupling_exploration_rad``
— at steady state an extra forcing F moves a joint by F / (alpha_y beta_y), so a 1-sd weight meeting a 1-sd
channel deviation at its kernel's centre offsets the joint by about that angle; the goal y with sd
``goal_std_m`` (the world's small/large goals lie ~60 mm apart, the paper's 8 mm).

Nominal traces S_nom (§2.4.5): the representation of the nominal run's final evaluation rollouts (its learned
flip on its own page), averaged over rollouts, on the 100 Hz step grid indexed by the nominal DMP's phase.
Normalisation and PCA come from the nominal run's learning traces (§2.4.6). The BioTac units are the nominal
run's (its ``sensor_seed``): the same pair of sensors throughout the study.
"""

from __future__ import annotations

import logging
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig

from ..primitives import (DMP, CoupledDMPPolicy, CouplingParams, DemoParams, NominalTraces,
                          PerceptualCoupling, TrajectoryPolicy, cartesian_goal, make_demonstrations)
from ..rewards import REPRESENTATIONS, fit_representation, trace_reward, tuft_features
from ..runs import RunDir, guard_run_folder
from ._common import (EVAL_STREAM, FLIPPED_DEG, LEARNING_STREAM, STUDY_STREAM, check_budget, check_choice,
                      check_positive_int, config_dataclass, make_search, open_recorder, rollout_seed, rollout_budget,
                      search_fingerprint, summarise_episodes)
from ._episodes import Episode, run_episode
from ._errors import LearningError
from ._loop import EpisodicSearch, Schedule
from ._skill import NominalSkill, load_skill, save_traces

log = logging.getLogger(__name__)

GOALS = ("known", "learned")
PAPER_UPDATES = {"known": 9, "learned": 16}  # §2.5.3 (fig. 2.11: 9 policy updates), §2.5.4 (16 policy updates)


class RepresentationSense:
    """The coupling's S_cur: tared touch (P_dc ``[2]``, electrodes ``[2, 19]``) -> the representation's channels."""

    def __init__(self, representation) -> None:
        self.representation = representation

    def __call__(self, pdc: np.ndarray, electrodes: np.ndarray) -> np.ndarray:
        return self.representation(tuft_features(pdc, electrodes, f"{self.representation.name} representation"))


def reachable_goal_y(arm, z_m: float, phi_rad: float, y0_m: float, step_m: float = 5e-4) -> tuple[float, float]:
    """The interval of goal y (m) around ``y0_m`` the arm reaches at height ``z_m`` and direction ``phi_rad``
    inside its joint limits (scanned at ``step_m``)."""
    from ..primitives import KinematicsError

    def ok(y: float) -> bool:
        try:
            arm.goal_to_joints(y, z_m, phi_rad)
            return True
        except KinematicsError:
            return False

    if not ok(y0_m):
        raise LearningError(f"the nominal's goal y = {y0_m:.4f} m is not reachable at z = {z_m:.4f} m", "goal")
    lo = hi = y0_m
    while ok(lo - step_m) and lo - y0_m > -1.0:
        lo -= step_m
    while ok(hi + step_m) and hi - y0_m < 1.0:
        hi += step_m
    return lo, hi


class AdaptationProblem:
    """theta -> (the DMP with its goal, the coupling); rollouts scored by eq. 2.22."""

    def __init__(self, env, skill: NominalSkill, representation, nominal_traces: np.ndarray, goal_mode: str,
                 known_goal: np.ndarray, coupling_params: CouplingParams, seed: int, recorder=None) -> None:
        self.env, self.skill, self.representation = env, skill, representation
        self.goal_mode, self.seed, self.recorder = goal_mode, int(seed), recorder
        self.step_s, self.steps = float(env.world.step_s), int(skill.steps)
        self.dmp = DMP(skill.dmp.weights, env.home_joints, known_goal if goal_mode == "known" else skill.dmp.goal,
                       skill.dmp.tau_s, skill.dmp.params, env.arm.limits)
        self.nominal = NominalTraces(nominal_traces, self.dmp.phase(np.arange(nominal_traces.shape[0]) * self.step_s))
        self.coupling = PerceptualCoupling.zeros(self.dmp.n_joints, self.nominal, coupling_params)
        self.sense = RepresentationSense(representation)
        self.goal_z, self.goal_phi = float(skill.goal_pose[1]), float(skill.goal_pose[2])
        self.goal_y0 = float(skill.goal_pose[0])
        self.goal_range = reachable_goal_y(env.arm, self.goal_z, self.goal_phi, self.goal_y0) \
            if goal_mode == "learned" else None
        self.goal_clamped = 0

    @property
    def n_coupling(self) -> int:
        return int(self.coupling.weights.size)

    @property
    def dims(self) -> int:
        return self.n_coupling + (1 if self.goal_mode == "learned" else 0)

    def initial_mean(self) -> np.ndarray:
        return np.concatenate([np.zeros(self.n_coupling), [self.goal_y0] if self.goal_mode == "learned" else []])

    def initial_cov(self, exploration_rad: float, goal_std_m: float) -> np.ndarray:
        if not (exploration_rad > 0 and goal_std_m > 0):
            raise LearningError("adapt.coupling_exploration_rad and adapt.goal_std_m must be > 0", "adapt")
        p = self.dmp.params
        sd = np.full(self.n_coupling, p.alpha_y * p.beta_y * float(exploration_rad))
        if self.goal_mode == "learned":
            sd = np.concatenate([sd, [float(goal_std_m)]])
        return np.diag(sd**2)

    def goal_y(self, theta: np.ndarray) -> float | None:
        if self.goal_mode != "learned":
            return None
        lo, hi = self.goal_range
        return float(np.clip(theta[-1], lo, hi))

    def policy(self, theta: np.ndarray):
        theta = np.asarray(theta, dtype=np.float64)
        if theta.shape != (self.dims,):
            raise LearningError(f"adaptation theta must be [{self.dims}], got {list(theta.shape)}", "theta")
        dmp = self.dmp
        y = self.goal_y(theta)
        if y is not None:
            if y != theta[-1]:
                self.goal_clamped += 1
            dmp = dmp.with_goal(cartesian_goal(self.env.arm, y, self.goal_z, self.goal_phi))
        coupling = self.coupling.with_theta(theta[: self.n_coupling])
        return CoupledDMPPolicy(dmp, coupling, self.sense, self.step_s)

    def traces(self, ep: Episode) -> np.ndarray:
        return self.representation.traces(ep.pdc, ep.electrodes)

    def rollouts(self, thetas: np.ndarray, seeds: list[int]) -> tuple[list[Episode], np.ndarray, np.ndarray]:
        episodes, per_channel = [], []
        for theta, seed in zip(np.atleast_2d(thetas), seeds):
            ep = run_episode(self.env, self.policy(theta), self.steps, seed, self.recorder)
            episodes.append(ep)
            per_channel.append(trace_reward(self.traces(ep), self.nominal.traces, per_channel=True,
                                            name=f"{self.representation.name} representation"))
        per = np.array(per_channel)
        return episodes, per.sum(axis=1), per

    def __call__(self, samples: np.ndarray, first: int):
        seeds = [rollout_seed(self.seed, LEARNING_STREAM, first + i) for i in range(len(samples))]
        episodes, rewards, per = self.rollouts(samples, seeds)
        records = []
        for i, ep in enumerate(episodes):
            rec = {f"reward_{c}": float(per[i, k]) for k, c in enumerate(self.representation.channels)}
            rec.update(binder_mm=ep.binder_displacement_mm,
                       final_page_angle_deg=float(np.degrees(ep.page_angle[-1])),
                       flipped=float(np.degrees(ep.page_angle[-1]) >= FLIPPED_DEG), final_pinch_y_m=float(ep.pinch[-1, 0]),
                       clipped=float(ep.clipped), truncated=float(ep.truncated))
            y = self.goal_y(samples[i])
            if y is not None:
                rec["goal_y_m"] = y
            records.append(rec)
        return rewards, records, sum(ep.sim_s for ep in episodes), sum(ep.wall_s for ep in episodes)


def _known_goal(skill: NominalSkill, env) -> np.ndarray:
    """§2.5.3: the goal "obtained from the human demonstration" for the novel page — the same demonstration
    settings the nominal run used, on the novel page (its end, in joint space)."""
    demo_cfg = skill.config.get("demo", {})
    params = demo_cfg.get("params") or {}
    demo = make_demonstrations(str(demo_cfg.get("family", "warping")), 1, env.geometry, env.arm,
                               seed=int(demo_cfg.get("seed", 0)),
                               params=DemoParams(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in params.items()}))[0]
    return demo.joints[-1].copy()


def _study(env, problem: AdaptationProblem, reps: dict, noms: dict, n: int, seed: int, bar_desc: str) -> dict[str, dict[str, np.ndarray]]:
    """§2.5.3 / fig. 2.9: eq. 2.22's reward under each representation for six trajectories on the novel page, ``n``
    rollouts each: Functional (semi-circular demonstrations), Warped_1 (the nominal applied unchanged: no coupling,
    the run's initial goal),
    Warped_2 / Warped_3 (warping demonstrations, flatter and less flat), Aggressive_1 (the yank lifts the binder)
    and Aggressive_2 (the yank pulls the binder toward the robot)."""
    from tqdm.auto import tqdm

    kinds = {
        "Functional": ("semi_circular", {}),
        "Warped_2": ("warping", {"warp_flatness": (0.25, 0.28)}),
        "Warped_3": ("warping", {"warp_flatness": (0.36, 0.40)}),
        "Aggressive_1": ("aggressive", {"yank_out_mm": (8.0, 12.0), "yank_up_mm": (60.0, 70.0)}),
        "Aggressive_2": ("aggressive", {"yank_out_mm": (50.0, 60.0), "yank_up_mm": (5.0, 10.0)}),
    }
    out: dict[str, dict[str, np.ndarray]] = {name: {} for name in reps}
    steps = problem.steps
    bar = tqdm(total=6 * n, desc=bar_desc, unit="rollout")
    episodes: dict[str, list[Episode]] = {}
    try:
        seeds = [rollout_seed(seed, STUDY_STREAM, i) for i in range(n)]
        eps = []
        for s in seeds:  # Warped_1: the nominal applied unchanged (no coupling, this run's initial goal)
            eps.append(run_episode(env, problem.policy(problem.initial_mean()), steps, s))
            bar.update(1)
        episodes["Warped_1"] = eps
        for ki, (label, (family, ranges)) in enumerate(kinds.items()):
            demos = make_demonstrations(family, n, env.geometry, env.arm, seed=seed * 7919 + 31 * ki,
                                        params=DemoParams(**ranges))
            eps = []
            for demo, s in zip(demos, seeds):
                eps.append(run_episode(env, TrajectoryPolicy.from_demonstration(demo, lead_s=problem.step_s), steps, s))
                bar.update(1)
            episodes[label] = eps
    finally:
        bar.close()
    order = ["Functional", "Warped_1", "Warped_2", "Warped_3", "Aggressive_1", "Aggressive_2"]
    for name, rep in reps.items():
        for label in order:
            out[name][label] = np.array([trace_reward(rep.traces(ep.pdc, ep.electrodes), noms[name])
                                         for ep in episodes[label]])
    return out


def flip_adapt_run(cfg: DictConfig, run_dir: str | Path) -> dict[str, Any]:
    """Run the flip_adapt recipe in ``run_dir``; returns (and writes) ``summary.json``."""
    from ..viz import plot_learning_curves, plot_paths, plot_reward_boxes, plot_trace_distributions

    from ..config import instantiate_env, validate_seed

    validate_seed(cfg, "seed")
    run = RunDir(run_dir)
    guard_run_folder(run.root, "flip_adapt", {"checkpoints", "metrics", "plots", "recordings", "summary.json", "skill.json", "traces"}, ["search.pt"], bool(cfg.resume))
    a, lc = cfg.adapt, cfg.learning
    rep_name = check_choice(str(cfg.representation), REPRESENTATIONS, "representation")
    goal_mode = check_choice(str(cfg.goal), GOALS, "goal")
    page = check_choice(str(cfg.page), ("small", "large"), "page")
    for key in ("eval_rollouts", "batch"):
        check_positive_int(lc[key], f"learning.{key}")
    check_positive_int(a.study_rollouts, "adapt.study_rollouts")
    coupling_params = config_dataclass(CouplingParams, a.coupling, "adapt.coupling")
    for key in ("coupling_exploration_rad", "goal_std_m"):
        if not (math.isfinite(float(a[key])) and float(a[key]) > 0):
            raise LearningError(f"adapt.{key} must be finite and > 0, got {a[key]!r}", f"adapt.{key}")
    skill = load_skill(cfg.nominal, "nominal")
    if skill.page == page:
        log.warning("flip_adapt: the nominal (%s) was learned on the %s page already: nothing to adapt to", cfg.nominal, page)
    reference = None
    if cfg.get("reference"):
        reference = load_skill(cfg.reference, "reference")
        if reference.page != page:
            raise LearningError(f"reference={cfg.reference} is a {reference.page}-page nominal; page is {page}",
                                "reference")
    total = rollout_budget(lc.rollouts, PAPER_UPDATES[goal_mode])
    check_budget(total, cfg.search)
    if int(lc.workers) != 1:
        raise LearningError("learning.workers: coupled rollouts are closed loop (each step needs the touch felt "
                            "now) and run in this process; use 1", "learning.workers")
    env = instantiate_env(cfg.env, page=page, seed=skill.sensor_seed)
    recorder = None
    try:
        if abs(float(env.world.step_s) - skill.step_s) > 1e-12 or int(env.world.episode_steps) != skill.steps:
            raise LearningError(f"env.world.episode_steps: this run's episodes ({int(env.world.episode_steps)} steps of "
                                f"{env.world.step_s} s) must match the nominal run's ({skill.steps} of {skill.step_s} s) "
                                "to compare traces", "env.world.episode_steps")
        step_s = skill.step_s
        reps = {name: fit_representation(name, skill.moments) for name in REPRESENTATIONS}
        noms = {name: rep.traces(skill.pdc, skill.electrodes).mean(axis=0) for name, rep in reps.items()}
        rep = reps[rep_name]
        known_goal = _known_goal(skill, env)
        recorder = open_recorder(cfg, run, env, page, skill.sensor_seed, "flip_adapt.mcap")
        problem = AdaptationProblem(env, skill, rep, noms[rep_name], goal_mode, known_goal, coupling_params,
                                    int(cfg.seed), recorder)
        mean0 = problem.initial_mean()
        cov0 = problem.initial_cov(float(a.coupling_exploration_rad), float(a.goal_std_m))
        search = make_search(cfg.search, mean0, cov0, int(cfg.seed))
        fingerprint = {"recipe": "flip_adapt", "nominal": str(Path(cfg.nominal).resolve()), "page": page,
                       "representation": rep_name, "goal": goal_mode, "seed": int(cfg.seed), "dims": problem.dims,
                       "search": search_fingerprint(search, cfg.search), "nominal_theta": skill.dmp.theta.tolist(),
                       "rollouts": total,
                       "exploration": [float(a.coupling_exploration_rad), float(a.goal_std_m)]}
        loop = EpisodicSearch(search, problem, Schedule(total),
                              run.checkpoints / "search.pt", fingerprint, logger=run.logger(cfg.logger.kind),
                              progress=bool(lc.progress), prefix=f"adapt_{rep_name}_{goal_mode}")
        resumed = loop.restore(bool(cfg.resume))
        t_start = time.perf_counter()
        history = loop.run()
        eval_seeds = [rollout_seed(int(cfg.seed), EVAL_STREAM, i) for i in range(int(lc.eval_rollouts))]
        ep0, r0, per0 = problem.rollouts(np.repeat(mean0[None], len(eval_seeds), 0), eval_seeds)
        mean1 = np.asarray(search.mean, dtype=np.float64)
        ep1, r1, per1 = problem.rollouts(np.repeat(mean1[None], len(eval_seeds), 0), eval_seeds)
        eval_sim = sum(ep.sim_s for ep in ep0 + ep1)
        eval_wall = sum(ep.wall_s for ep in ep0 + ep1)
        initial = summarise_episodes(ep0, r0, step_s, problem.dmp.tau_s)
        final = summarise_episodes(ep1, r1, step_s, problem.dmp.tau_s)
        for d, per, eps in ((initial, per0, ep0), (final, per1, ep1)):
            d["reward_per_channel"] = dict(zip(rep.channels, per.mean(axis=0).tolist()))
            d["final_pinch_y_m"] = float(np.mean([e.pinch[-1, 0] for e in eps]))
        goal_y = {"mode": goal_mode, "nominal_y_m": problem.goal_y0,
                  "novel_demo_goal_y_m": float(env.arm.fk(known_goal)[0]),
                  "initial_y_m": problem.goal_y(mean0), "learned_y_m": problem.goal_y(mean1),
                  "learned_sd_m": math.sqrt(float(np.asarray(search.cov)[-1, -1])) if goal_mode == "learned" else None,
                  "clamped_samples": problem.goal_clamped,
                  "reachable_range_m": list(problem.goal_range) if problem.goal_range else None}
        if reference is not None:
            goal_y["reference_y_m"] = float(reference.goal_pose[0])
        save_traces(run.root / "traces" / "final.npz", pdc=np.stack([e.pdc for e in ep1]),
                    electrodes=np.stack([e.electrodes for e in ep1]), pinch=np.stack([e.pinch for e in ep1]))
        save_traces(run.root / "traces" / "initial.npz", pdc=np.stack([e.pdc for e in ep0]),
                    electrodes=np.stack([e.electrodes for e in ep0]), pinch=np.stack([e.pinch for e in ep0]))
        sim_s, wall_s = history.sim_s + eval_sim, history.wall_s + eval_wall
        # figures 2.11 / 2.13 / 2.14: traces and rewards against the nominal, before and after, and the ideal
        groups = {f"nominal on its {skill.page} page": rep.traces(skill.pdc, skill.electrodes),
                  f"nominal on the {page} page (before)": np.stack([problem.traces(e) for e in ep0]),
                  "adapted (after)": np.stack([problem.traces(e) for e in ep1])}
        colours = {f"nominal on its {skill.page} page": "tab:blue", f"nominal on the {page} page (before)": "tab:red",
                   "adapted (after)": "tab:orange"}
        boxes = {"before": per0, "after": per1}
        summary_ref = None
        if reference is not None:
            ref_traces = rep.traces(reference.pdc, reference.electrodes)
            label = f"{page}-page nominal (ideal)"
            groups[label] = ref_traces
            colours[label] = "tab:green"
            ref_per = trace_reward(ref_traces, noms[rep_name], per_channel=True)
            boxes["ideal"] = ref_per
            summary_ref = {"reward_mean": float(ref_per.sum(axis=1).mean()),
                           "reward_per_channel": dict(zip(rep.channels, ref_per.mean(axis=0).tolist()))}
        title = f"{rep_name} representation, goal {goal_mode}"
        plot_trace_distributions(groups, rep.channels, step_s, run.plots / "traces_vs_nominal.png", colours, title)
        plot_reward_boxes(boxes, run.plots / "reward_boxes.png", title + ": eq. 2.22 per channel",
                          channels=rep.channels, colours={"before": "tab:red", "after": "tab:orange", "ideal": "tab:green"})
        plot_learning_curves(history, run.plots / "learning_curve.png", int(lc.batch),
                             title=f"adaptation {skill.page} -> {page}, {title}")
        plot_paths({"before": ep0, "after": ep1}, run.plots / "gripper_path.png",
                   {"before": "tab:red", "after": "tab:orange"}, title=f"{page} page: pinch-point path, {title}")
        study = None
        if bool(a.study):
            res = _study(env, problem, reps, noms, int(a.study_rollouts), int(cfg.seed), "fig. 2.9 study")
            study = {name: {k: {"mean": float(v.mean()), "std": float(v.std())} for k, v in rows.items()}
                     for name, rows in res.items()}
            for name, rows in res.items():
                plot_reward_boxes(rows, run.plots / f"study_{name}.png",
                                  f"{page} page: eq. 2.22 reward, {name} representation (fig. 2.9)",
                                  colours={"Functional": "tab:green"})
        pca = reps["pca"]
        summary: dict[str, Any] = {
            "nominal": str(cfg.nominal), "page": page, "representation": rep_name, "goal": goal_mode,
            "seed": int(cfg.seed), "search": str(cfg.search.get("_target_")), "dims": problem.dims,
            "updates": len(history.updates), "rollouts": history.rollouts, "resumed": resumed,
            "learning_curve": history.learning_curve(int(lc.batch)),
            "success_curve": history.batched("flipped", int(lc.batch)),
            "initial": initial, "final": final, "goal_y": goal_y, "reference": summary_ref,
            "pca_explained_variance_ratio": pca.explained_variance_ratio.tolist(),
            "pca_explained_variance": pca.explained_variance,
            "study": study,
            "realtime_factor": sim_s / wall_s if wall_s > 0 else float("nan"),
            "sim_seconds": sim_s, "rollout_wall_seconds": wall_s, "wall_seconds": time.perf_counter() - t_start,
            "clipped_targets": int(sum(rec["clipped"] for rec in history.records)),
            "truncated_rollouts": int(sum(rec["truncated"] for rec in history.records)),
            "final_theta": mean1.tolist(),
        }
        if recorder is not None:
            summary["recording"] = str(recorder.path)
        run.write_summary(summary)
        log.info("flip_adapt %s/%s: reward %.3f -> %.3f, goal y %s -> %s -> %s", rep_name, goal_mode,
                 initial["reward_mean"], final["reward_mean"], goal_y["initial_y_m"], goal_y["learned_y_m"], run.root)
        return summary
    finally:
        if recorder is not None:
            recorder.close()
        env.close()

