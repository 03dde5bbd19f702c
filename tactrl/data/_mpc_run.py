"""The closed-loop latent MPC of dissertation §3.4.6 behind ``recipes/run_mpc.py``.

Per episode, in one uninterrupted env episode (so the world model's filter sees the whole history):

1. draw a start and a goal configuration (d, alpha) in the workspace (seeded, the same pairs for every mode);
2. position the gripper at the start, then at the goal, with a privileged controller on
   ``("state","gripper_xy")`` that moves along straight lines in (d, alpha) (the sector is convex there);
   after settling, the filtered latent q(o) at the goal is the goal latent x_g (*moving there and encoding
   the touch*);
3. return to the start and settle;
4. run the MPC policy (:class:`tactrl.planning.MPCPolicy`) from touch alone until the filtered latent is within
   ``loop.tolerance`` of x_g (success) or a new MPC iteration would exceed ``loop.max_iterations`` (or
   ``loop.max_steps`` steps pass). An *iteration* is one solve of the planner; with ``planner.receding=plan``
   (the paper's choice, this recipe's default) it runs the whole N-step plan.

Figures: success rate, iterations, the privileged final error |d - d_g| (mm) and |alpha - alpha_g| (deg)
against the configuration at which x_g was encoded, the fig. 3.13 plan consistency (each iteration's start
latent against the end state the previous iteration's plan predicted for that moment), the planner's solve
times. Plots: ``plots/latent_plans.png`` (fig. 3.12) and ``plots/plan_consistency.png`` (fig. 3.13).

Recording (``recordings/run_mpc.mcap``): every step of every episode, env keys plus the plan channels
``("plan", ...)`` of :mod:`tactrl.planning._policy`; during the positioning phases the plan channels hold NaN
and ``("plan","status")`` -1, and ``("loop","phase")`` [1] says which phase a step belongs to (:data:`PHASES`).
"""

from __future__ import annotations

import io
import logging
import math
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDict, TensorDictBase
from torchrl.envs.utils import step_mdp
from tqdm.auto import tqdm

from ..config import ConfigError, instantiate_env, validate_logger, validate_recorder, validate_seed, validate_threads
from ..planning import ClosedLoopParams as LoopParams
from ..runs import RunDir, atomic_write_bytes, guard_run_folder

log = logging.getLogger(__name__)

PHASES = {"to_start": 0, "to_goal": 1, "return": 2, "mpc": 3}
EPISODES_FILE = "run_mpc_episodes.pt"
SOLVING = (0, 1, 3, 4)  # PlanStatus values of steps that solved (or tried to): not FOLLOWING (2)


def _err(message: str, key: str) -> ConfigError:
    return ConfigError(f"{key}: {message}")


# ---- start/goal pairs ---------------------------------------------------------------------------------------------
def draw_pairs(workspace: Any, n: int, loop: LoopParams, seed: int) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """``n`` ((d0, alpha0), (d_g, alpha_g)) pairs (m, rad) drawn uniformly inside the workspace's margins,
    at least ``loop.min_separation_m`` apart."""
    rng = np.random.default_rng([int(seed), 8])
    d_lo, d_hi = workspace.d_min + loop.d_margin_m, workspace.d_max - loop.d_margin_m
    a_lo = workspace.alpha_min + math.radians(loop.alpha_margin_deg)
    a_hi = workspace.alpha_max - math.radians(loop.alpha_margin_deg)
    if not (d_lo < d_hi and a_lo < a_hi):
        raise _err(f"the margins leave no workspace (d in [{d_lo:.3f}, {d_hi:.3f}] m, alpha in "
                          f"[{math.degrees(a_lo):.1f}, {math.degrees(a_hi):.1f}] deg)", key="loop.d_margin_m")
    pairs = []
    for _ in range(n):
        for _attempt in range(1000):
            p = (float(rng.uniform(d_lo, d_hi)), float(rng.uniform(a_lo, a_hi)))
            q = (float(rng.uniform(d_lo, d_hi)), float(rng.uniform(a_lo, a_hi)))
            if np.hypot(*(workspace.to_xy(*p) - workspace.to_xy(*q))) >= loop.min_separation_m:
                break
        else:
            raise _err(f"no pair {loop.min_separation_m} m apart fits the workspace", key="loop.min_separation_m")
        pairs.append((p, q))
    return pairs


# ---- one episode --------------------------------------------------------------------------------------------------
class _Episode:
    """Steps the env, filters every frame with the policy's encoder and keeps what plots and recordings need."""

    def __init__(self, env, policy, horizon: int, n_x: int) -> None:
        self.env, self.policy, self.N, self.n_x = env, policy, horizon, n_x
        self.steps: list[TensorDictBase] = []
        self.map_z: list[np.ndarray] = []
        self.map_state: list[tuple[float, float]] = []
        self.td = env.reset()

    def _blank_plan(self, td: TensorDictBase, phase: str) -> None:
        N, nx = self.N, self.n_x
        nan = float("nan")
        td.set(("plan", "mean"), torch.full((N + 1, nx), nan))
        td.set(("plan", "cov"), torch.full((N + 1, nx, nx), nan))
        td.set(("plan", "status"), torch.full((1,), -1, dtype=torch.int64))
        td.set(("plan", "solve_ms"), torch.full((1,), nan))
        td.set(("plan", "goal"), torch.full((nx,), nan))
        td.set(("plan", "goal_uncertain"), torch.zeros(1, dtype=torch.bool))
        td.set(("plan", "clipped"), torch.zeros(1, dtype=torch.bool))
        td.set(("loop", "phase"), torch.full((1,), PHASES[phase], dtype=torch.int64))

    def _keep(self, td: TensorDictBase) -> None:
        self.map_z.append(td.get(("plan", "latent")).numpy().astype(np.float64))
        self.map_state.append((float(td.get(("state", "cable_length"))), float(td.get(("state", "cable_angle")))))

    def _step(self, td: TensorDictBase) -> None:
        out = self.env.step(td)
        self.steps.append(out.clone())
        self.td = step_mdp(out, keep_other=True)

    def _frame(self, action: np.ndarray, phase: str) -> np.ndarray:
        """Filter the current frame (the command ``action`` about to be applied), keep it, step."""
        td = self.td
        td.set("action", torch.as_tensor(action, dtype=torch.float32))
        x, _ = self.policy.observe(td)
        self._blank_plan(td, phase)
        self._keep(td)
        self._step(td)
        return x

    def position(self, target: tuple[float, float], loop: LoopParams, phase: str
                 ) -> tuple[tuple[float, float], np.ndarray]:
        """Drive the gripper to ``target`` (d, alpha) along a straight (d, alpha) line, then hold
        ``settle_steps``; every frame is filtered. Returns the cable's (d, alpha) at the last settled frame
        and that frame's filtered latent q(o) [n_x] (the encoded touch there)."""
        w = self.env.world
        vmax = min(float(loop.position_speed_m_per_s), float(w.max_speed_m_per_s))
        dt = float(w.step_s)
        for _ in range(loop.position_max_steps):
            xy = self.td.get(("state", "gripper_xy")).numpy().astype(np.float64)
            d, a = math.hypot(*xy), math.atan2(xy[1], xy[0])
            err_d, err_a = target[0] - d, target[1] - a
            if math.hypot(err_d, d * err_a) <= loop.position_tolerance_m:
                break
            rate_d, rate_a = loop.position_gain * err_d / dt, loop.position_gain * err_a / dt
            v = rate_d * np.array([math.cos(a), math.sin(a)]) + d * rate_a * np.array([-math.sin(a), math.cos(a)])
            speed = float(np.hypot(*v))
            if speed > vmax:
                v *= vmax / speed
            self._frame(v, phase)
        for _ in range(loop.settle_steps):  # hold still at the target
            state = (float(self.td.get(("state", "cable_length"))), float(self.td.get(("state", "cable_angle"))))
            x = self._frame(np.zeros(2), phase)
        return state, x


def _run_episode(env, policy, pair, loop: LoopParams, horizon: int, n_x: int) -> tuple[dict, TensorDictBase]:
    ep = _Episode(env, policy, horizon, n_x)
    policy.reset()
    start, goal = pair
    ep.position(start, loop, "to_start")
    goal_state, goal_latent = ep.position(goal, loop, "to_goal")
    start_state, _ = ep.position(start, loop, "return")
    policy.set_goal(goal_latent)
    iterations, steps, success = 0, 0, False
    plans, path, consistency, solve_ms, statuses = [], [], [], [], []
    prev_plan, prev_age = None, 0
    start_latent = None
    cap = loop.step_cap(horizon)
    goal_uncertain = False
    while steps < cap:
        td = ep.td
        policy(td)
        z = td.get(("plan", "latent")).numpy().astype(np.float64)
        if start_latent is None:
            start_latent = z
        status = int(td.get(("plan", "status")))
        if np.linalg.norm(z - goal_latent) < loop.tolerance:
            success = True
            path.append(z)
            break
        if status in SOLVING:
            if iterations == loop.max_iterations:
                break
            iterations += 1
            if prev_plan is not None:
                consistency.append(float(np.linalg.norm(z - prev_plan[min(prev_age, horizon)])))
            mean, cov = td.get(("plan", "mean")).numpy(), td.get(("plan", "cov")).numpy()
            plans.append((mean.astype(np.float64), cov.astype(np.float64)))
            prev_plan, prev_age = mean.astype(np.float64), 0
            solve_ms.append(float(td.get(("plan", "solve_ms"))))
        statuses.append(status)
        goal_uncertain |= bool(td.get(("plan", "goal_uncertain")))
        td.set(("loop", "phase"), torch.full((1,), PHASES["mpc"], dtype=torch.int64))
        ep._keep(td)
        path.append(z)
        ep._step(td)
        prev_age += 1
        steps += 1
    d, a, _ = env.cable_state()
    result = {
        "success": success, "iterations": iterations, "steps": steps,
        "start": {"d_m": start_state[0], "alpha_rad": start_state[1]},
        "goal": {"d_m": goal_state[0], "alpha_rad": goal_state[1]},
        "final": {"d_m": d, "alpha_rad": a},
        "final_error": {"d_mm": 1e3 * abs(d - goal_state[0]), "alpha_deg": math.degrees(abs(a - goal_state[1]))},
        "final_latent_distance": float(np.linalg.norm((path[-1] if path else goal_latent) - goal_latent)),
        "goal_latent": goal_latent, "start_latent": start_latent, "plans": plans, "path": np.asarray(path),
        "plan_consistency": consistency, "solve_ms": solve_ms, "statuses": statuses,
        "goal_uncertain": goal_uncertain, "fallbacks": sum(s in (3, 4) for s in statuses),
        "map_z": np.asarray(ep.map_z), "map_state": np.asarray(ep.map_state),
    }
    return result, torch.stack(ep.steps)


# ---- the job ------------------------------------------------------------------------------------------------------
def load_planning_models(checkpoint: str | Path, latent_gp: str | Path | None = None):
    """The world model of a ``train_world_model`` run and the latent SVGP (of ``latent_gp``, a
    ``train_latent_gp`` run, or the world-model run's own); a GP trained on another world model fails
    (:class:`tactrl.models.CheckpointMismatchError` naming the state hashes)."""
    from ..models import ModelError, load_latent_gp, load_world_model

    ckpt = Path(checkpoint)
    if not (ckpt / "checkpoints" / "world_model.pt").is_file() and not ckpt.is_file():
        raise ModelError(f"{ckpt} holds no checkpoints/world_model.pt (give a train_world_model run folder)",
                         key="checkpoint")
    model = load_world_model(ckpt)
    gp = load_latent_gp(latent_gp if latent_gp is not None else ckpt, world_model=model)
    return model, gp


def _applied_action_key(model) -> Any:
    """The filter's previous action is the action the world model was trained on: the command (``None``: the
    policy's own) or what the env executed."""
    key = str((getattr(model, "provenance", {}).get("data") or {}).get("action_key", "action"))
    return None if key == "action" else tuple(key.split("/"))


def check_run_mpc(c: dict, model, gp, env_world, params) -> None:
    """Agreement of the config with the models and the env, before anything runs (keys named)."""
    if int(gp.n_x) != int(model.latent_dim) or int(gp.n_u) != int(model.action_dim):
        raise _err(f"the latent GP maps (n_x={gp.n_x}, n_u={gp.n_u}), the world model has latent_dim="
                          f"{model.latent_dim}, action_dim={model.action_dim}", key="latent_gp_run")
    if float(params.max_speed_m_per_s) > float(env_world.max_speed_m_per_s) + 1e-12:
        raise _err(f"{params.max_speed_m_per_s} m/s exceeds the env's speed bound "
                          f"env.world.max_speed_m_per_s={env_world.max_speed_m_per_s}", key="planner.max_speed_m_per_s")
    if float(c["loop"]["position_speed_m_per_s"]) > float(env_world.max_speed_m_per_s):
        raise _err(f"exceeds the env's speed bound env.world.max_speed_m_per_s={env_world.max_speed_m_per_s}",
                   key="loop.position_speed_m_per_s")
    if int(model.action_dim) != 2:
        raise _err(f"the cable env's action is 2-D, the world model expects {model.action_dim}",
                          key="checkpoint")


def run_mpc_run(cfg: DictConfig, run_dir: str | Path) -> dict[str, Any]:
    """Run ``recipes/run_mpc.py`` in ``run_dir``; returns (and writes) ``summary.json``."""
    from ..planning import ChanceConstrainedMPC, MPCParams, MPCPolicy, latent_gp_dynamics

    start_time, cpu0 = time.perf_counter(), time.process_time()
    c = OmegaConf.to_container(cfg, resolve=True)
    validate_seed(c)
    validate_threads(c.get("threads"))
    validate_logger(c["logger"]["kind"])
    if cfg.get("recorder") is not None:
        validate_recorder(cfg.recorder)
    loop = LoopParams.from_mapping(c["loop"])
    planner_cfg = dict(c["planner"])
    modes = list(c.get("modes") or [planner_cfg["mode"]])
    for m in modes:
        if m not in ("fast", "exact"):
            raise _err(f"each mode must be 'fast' or 'exact', got {m!r}", key="modes")
    base = MPCParams.from_mapping(planner_cfg)  # every planner key checked now, naming it
    if c.get("threads") is not None:
        torch.set_num_threads(int(c["threads"]))
    model, gp = load_planning_models(c["checkpoint"], c.get("latent_gp_run"))
    probe = instantiate_env(cfg.env)
    if not hasattr(probe, "workspace"):
        probe.close()
        raise ConfigError(f"env: expected an env with the cable task's (d, alpha) workspace, which the MPC plans in "
                          f"(env=cable), got {cfg.env.get('_target_')}")
    world, workspace, params_dict = probe.world, probe.workspace, probe.params_dict()
    probe.close()
    check_run_mpc(c, model, gp, world, base)
    need = loop.episode_steps_needed(base.horizon)
    if int(world.episode_steps) < need:
        raise _err(f"an episode needs up to {need} steps (3 positioning moves + the MPC's step cap), the env "
                          f"ends episodes after {world.episode_steps}", key="env.world.episode_steps")
    run = RunDir(run_dir)
    guard_run_folder(run.root, "run_mpc", {"checkpoints", "metrics", "plots", "recordings", "summary.json"},
                     [EPISODES_FILE], bool(c["resume"]))
    pairs = draw_pairs(workspace, loop.episodes, loop, int(c["seed"]))
    done_file = run.checkpoints / EPISODES_FILE
    results: dict[str, list[dict]] = {m: [] for m in modes}
    if done_file.is_file():
        if not bool(c["resume"]):
            raise FileExistsError(f"{done_file} exists: pass resume=true to continue this run, or run in a new folder")
        saved = torch.load(done_file, weights_only=False)
        if saved.get("fingerprint") != _fingerprint(c, model, gp):
            raise _err(f"{done_file} was written by another configuration or model; run in a new folder",
                              key="resume")
        results.update(saved["results"])
    dyn = latent_gp_dynamics(gp)
    logger = run.logger(c["logger"]["kind"])
    from ._run import open_configured_recorder

    finished = all(len(results[m]) >= loop.episodes for m in modes)  # resumed when done: nothing to record
    recorder = None if finished else open_configured_recorder(cfg.recorder, run.recordings, config=c,
                                                              params=params_dict, env=probe)
    applied_key = _applied_action_key(model)
    total = len(modes) * loop.episodes
    bar = tqdm(total=total, initial=sum(len(v) for v in results.values()), desc="run_mpc", unit="episode",
               disable=not bool(c["progress"]))
    step_idx = sum(len(v) for v in results.values())
    try:
        for mode in modes:
            have = len(results[mode])
            if have >= loop.episodes:
                continue
            params = MPCParams.from_mapping({**planner_cfg, "mode": mode})
            if mode != base.mode:  # the other mode's own solver defaults
                params = MPCParams.from_mapping({**planner_cfg, "mode": mode, "solver": None, "hessian": None,
                                                 "max_iter": None})
            planner = ChanceConstrainedMPC(dyn, params)
            policy = MPCPolicy(planner, model, applied_action_key=applied_key)
            env = instantiate(cfg.env, _convert_="object", seed=int(c["seed"]), first_episode=have)
            try:
                for k in range(have, loop.episodes):
                    res, traj = _run_episode(env, policy, pairs[k], loop, params.horizon, dyn.n_x)
                    res.update(mode=mode, episode=k)
                    results[mode].append(res)
                    if recorder is not None:
                        recorder.write(traj)
                        recorder.end_episode()
                    _log_episode(logger, res, step_idx)
                    step_idx += 1
                    buf = io.BytesIO()
                    torch.save({"fingerprint": _fingerprint(c, model, gp), "results": results}, buf)
                    atomic_write_bytes(done_file, buf.getvalue())
                    bar.update(1)
                    ok = [r["success"] for r in results[mode]]
                    bar.set_postfix(mode=mode, success=f"{sum(ok)}/{len(ok)}", iters=res["iterations"])
            finally:
                env.close()
    finally:
        bar.close()
        if recorder is not None:
            recorder.close()
    summary = summarize(results, modes, loop, base.horizon)
    summary.update(seed=int(c["seed"]), checkpoint=str(Path(c["checkpoint"]).resolve()),
                   receding=base.receding, tolerance=loop.tolerance, max_iterations=loop.max_iterations,
                   wall_seconds=time.perf_counter() - start_time, cpu_seconds=time.process_time() - cpu0,
                   recording=str(recorder.path) if recorder is not None else  # resumed when done: the last one
                   max(map(str, (run.root / "recordings").glob("*.mcap")), key=lambda f: Path(f).stat().st_mtime_ns,
                       default=None))
    if c["plots"]["enabled"]:
        try:
            _plots(run, results[modes[0]], int(c["plots"]["episodes"]), modes[0])
        except Exception as err:  # noqa: BLE001 - plots never lose a finished run
            log.warning("plots failed (%s: %s); the summary is saved", type(err).__name__, err)
    run.write_summary(summary)
    log.info("run_mpc: success %s over %d episodes -> %s", summary["success_rate"], summary["episodes"], run.root)
    return summary


def _fingerprint(c: dict, model, gp) -> dict:
    from ..models import state_hash

    loop = {k: v for k, v in c["loop"].items() if k != "episodes"}  # a resumed run may add episodes
    return {"loop": loop, "planner": c["planner"], "modes": c.get("modes"), "seed": c["seed"],
            "env": c["env"], "world_model": state_hash(model), "latent_gp": state_hash(gp)}


def _log_episode(logger, res: dict, step: int) -> None:
    prefix = f"run_mpc/{res['mode']}"
    logger.log_scalar(f"{prefix}/success", float(res["success"]), step=step)
    logger.log_scalar(f"{prefix}/iterations", float(res["iterations"]), step=step)
    logger.log_scalar(f"{prefix}/final_error_d_mm", res["final_error"]["d_mm"], step=step)
    logger.log_scalar(f"{prefix}/final_error_alpha_deg", res["final_error"]["alpha_deg"], step=step)
    logger.log_scalar(f"{prefix}/final_latent_distance", res["final_latent_distance"], step=step)
    if res["solve_ms"]:
        logger.log_scalar(f"{prefix}/solve_ms_median", float(np.median(res["solve_ms"])), step=step)


def _stats(v: list[float]) -> dict[str, float | None]:
    if not v:
        return {"median": None, "p95": None}
    return {"median": float(np.median(v)), "p95": float(np.percentile(v, 95))}


def summarize(results: dict[str, list[dict]], modes: list[str], loop: LoopParams, horizon: int) -> dict[str, Any]:
    """``summary.json``'s figures: the first mode's at the top level, every mode's under ``per_mode``."""
    per_mode = {}
    for m in modes:
        rs = results[m]
        ms = [t for r in rs for t in r["solve_ms"]]
        cons = [d for r in rs for d in r["plan_consistency"]]
        per_mode[m] = {
            "success_rate": float(np.mean([r["success"] for r in rs])) if rs else 0.0,
            "episodes": len(rs),
            "median_iterations": float(np.median([r["iterations"] for r in rs])) if rs else None,
            "median_iterations_successful": (float(np.median([r["iterations"] for r in rs if r["success"]]))
                                             if any(r["success"] for r in rs) else None),
            "final_error": {"d_mm": float(np.median([r["final_error"]["d_mm"] for r in rs])) if rs else None,
                            "alpha_deg": float(np.median([r["final_error"]["alpha_deg"] for r in rs])) if rs else None},
            "final_latent_distance_median": float(np.median([r["final_latent_distance"] for r in rs])) if rs else None,
            "plan_consistency": _stats(cons),
            "solve_ms": _stats(ms),
            "solve_ms_cold": _stats([r["solve_ms"][0] for r in rs if r["solve_ms"]]),
            "solve_ms_warm": _stats([t for r in rs for t in r["solve_ms"][1:]]),
            "fallback_steps": int(sum(r["fallbacks"] for r in rs)),
            "goal_uncertain_episodes": int(sum(r["goal_uncertain"] for r in rs)),
            "episode_results": [{"episode": r["episode"], "success": r["success"], "iterations": r["iterations"],
                                 "steps": r["steps"], "start": r["start"], "goal": r["goal"], "final": r["final"],
                                 "final_error": r["final_error"], "final_latent_distance": r["final_latent_distance"]}
                                for r in rs],
        }
    first = per_mode[modes[0]]
    return {
        "mode": modes[0],
        "success_rate": first["success_rate"],
        "episodes": first["episodes"],
        "median_iterations": first["median_iterations"],
        "final_error": first["final_error"],
        "plan_consistency": first["plan_consistency"],
        "solve_ms": {m: per_mode[m]["solve_ms"] for m in modes},
        "per_mode": per_mode,
        "loop": asdict(loop),
        "horizon": horizon,
    }


def _plots(run: RunDir, rs: list[dict], n_show: int, mode: str) -> None:
    from ..viz import plot_latent_plans, plot_plan_consistency

    if not rs:
        return
    z = np.concatenate([r["map_z"] for r in rs])
    st = np.concatenate([r["map_state"] for r in rs])
    shown = [{"plans": r["plans"], "path": r["path"], "start": r["start_latent"], "goal": r["goal_latent"],
              "success": r["success"]} for r in rs[:max(0, n_show)]]
    rate = np.mean([r["success"] for r in rs])
    plot_latent_plans(z, st[:, 0], st[:, 1], shown, run.plots / "latent_plans.png",
                      title=f"closed-loop latent MPC ({mode}): {len(shown)} of {len(rs)} episodes, success {rate:.0%}")
    plot_plan_consistency([r["plan_consistency"] for r in rs], run.plots / "plan_consistency.png",
                          title=f"plan consistency ({mode}, fig. 3.13)")
