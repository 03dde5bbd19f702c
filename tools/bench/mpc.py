"""Chance-constrained latent MPC: solve times of both modes and closed-loop success (issue 8's numbers).

One model, one run, one JSON line per measurement:

- ``build_s``: problem construction (and C compilation with ``--jit``; ``cached`` says whether the
  compiled library came from the cache).
- ``solve_ms``: per control step (covariance propagation + NLP + checks), ``cold`` (an episode's first
  solve) and ``warm`` (the following steps, receding horizon applying u_0), median and p95, wall clock
  and this thread's CPU time (the machine is shared: CPU time is the steadier figure); the reference is a
  gpytorch-only 25-step mean rollout of the same model measured in the same run, with the ratio.
- ``solver_iterations``: median SQP / IPOPT iterations, cold and warm.
- ``closed_loop``: success rate over the same start/goal pairs for both modes, MPC iterations as in
  §3.4.6 (each iteration solves once and runs the plan until the goal tolerance is met or the plan ends),
  final latent error and, for the synthetic system, the physical error in d (mm) and α (deg).

``--latent-gp RUN`` takes the latent SVGP of a ``train_latent_gp`` / ``train_world_model`` run (e.g. the
pipeline's ``<run>/latent_gp``): solve times at latents drawn from its training data region, the gpytorch
reference through ``LatentSVGP.predict_gpytorch``, and the closed loop on the GP's own predictive distribution
(starts and goals drawn among the latents the world model saw: the inducing inputs' latent part).

``--model synthetic`` (default) fits a latent SVGP (100 inducing points, the CONTRACTS.md layout) to the
cable-like polar system of ``tactrl.planning.testing`` and closes the loop on that true system. ``--model
PATH`` takes an exported SVGP file (``ExportedSVGP.save``) with ``--input-scale``/``--input-shift``;
its closed loop samples the GP itself. Usage::

    .venv/bin/python tools/bench/mpc.py                  # both modes, 20 pairs, VM
    .venv/bin/python tools/bench/mpc.py --jit            # compiled (first run compiles, then cached)
    .venv/bin/python tools/bench/mpc.py --quick          # tiny sizes (what the test runs)
    .venv/bin/python tools/bench/mpc.py --latent-gp outputs/cable_pipeline/<date>/<time>/latent_gp
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from tactrl.planning import (  # noqa: E402
    ChanceConstrainedMPC, ExportedSVGP, MPCParams, PlanStatus, export_svgp, gp_dynamics,
)
from tactrl.planning._compile import default_cache_dir  # noqa: E402
from tactrl.planning.testing import PolarLatentSystem, SyntheticLatentGP, fit_latent_gp, make_svgp  # noqa: E402


def emit(**row) -> None:
    print(json.dumps(row), flush=True)


def synthetic_model(system: PolarLatentSystem, args) -> tuple[ExportedSVGP, np.ndarray, np.ndarray, object]:
    """Fit (or load from the cache) the latent SVGP of the polar system; returns the export, its input map
    and the gpytorch pair (None when loaded from the cache)."""
    key = hashlib.sha256(json.dumps([args.transitions, args.inducing, args.fit_iterations, args.seed,
                                     repr(system)]).encode()).hexdigest()[:16]
    path = default_cache_dir(args.cache_dir) / f"bench_polar_svgp-{key}.casadi"
    weights = path.with_suffix(".pt")
    shift = np.zeros(4)
    scale = np.array([1.0, 1.0, system.max_speed_m_per_s, system.max_speed_m_per_s])
    t0 = time.perf_counter()
    if weights.exists():  # fitted before with the same settings: reload instead of refitting
        import torch

        sd = torch.load(weights, weights_only=True)
        model, likelihood = make_svgp(4, 2, args.inducing, seed=args.seed)
        model.load_state_dict(sd["model"])
        likelihood.load_state_dict(sd["likelihood"])
        model.train()
        model(torch.zeros(1, 4, dtype=torch.float64))  # clear gpytorch's cached q(u)
        model.eval()
        likelihood.eval()
        gp = SyntheticLatentGP(model, likelihood, shift, scale)
        cached = True
    else:
        gp = fit_latent_gp(system, transitions=args.transitions, num_inducing=args.inducing,
                           iterations=args.fit_iterations, seed=args.seed)
        cached = False
    fit_s = time.perf_counter() - t0
    exported = export_svgp(gp.model, gp.likelihood)
    if not cached:
        import torch

        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = weights.with_suffix(".pt.tmp")
        torch.save({"model": gp.model.state_dict(), "likelihood": gp.likelihood.state_dict()}, tmp)
        tmp.replace(weights)
        exported.save(path, overwrite=True)
    emit(figure="model", kind="synthetic_polar", inducing=args.inducing, transitions=args.transitions,
         fit_s=round(fit_s, 2), fit_cached=cached, saved=str(path), fingerprint=exported.fingerprint[:16])
    np.testing.assert_allclose(gp.input_scale, scale)
    return exported, shift, scale, gp


def gpytorch_rollout_ms(gp, steps: int, repeats: int = 20, x0=None) -> tuple[float, float]:
    """Median wall and CPU ms of a 25-step mean rollout by gpytorch alone (the reference)."""
    import torch

    n_x = int(np.asarray(gp.input_shift).shape[0]) - 2
    x = torch.zeros(1, n_x, dtype=torch.float64) if x0 is None else torch.as_tensor(x0, dtype=torch.float64).reshape(1, -1)
    u = torch.full((1, 2), 0.01, dtype=torch.float64)
    shift = torch.as_tensor(gp.input_shift, dtype=torch.float64)
    scale = torch.as_tensor(gp.input_scale, dtype=torch.float64)
    wall, cpu = [], []
    with torch.no_grad():
        for _ in range(repeats + 2):
            t0, c0 = time.perf_counter(), time.thread_time()
            xi = x
            for _ in range(steps):
                z = (torch.cat([xi, u], dim=-1) - shift) / scale
                xi = xi + gp.likelihood(gp.model(z)).mean.reshape(1, n_x)
            wall.append(time.perf_counter() - t0)
            cpu.append(time.thread_time() - c0)
    return 1e3 * float(np.median(wall[2:])), 1e3 * float(np.median(cpu[2:]))


def time_mode(planner: ChanceConstrainedMPC, system, step, x0, goal, steps: int, rng) -> dict:
    planner.reset()
    wall, cpu, iters, statuses = [], [], [], []
    x = np.array(x0, dtype=float)
    for _ in range(steps):
        c0 = time.thread_time()
        u, plan = planner.control(x, goal)
        cpu.append(1e3 * (time.thread_time() - c0))
        wall.append(plan.solve_ms)
        iters.append(plan.iterations)
        statuses.append(int(plan.status))
        x = step(x, u, rng)
    return {"wall": wall, "cpu": cpu, "iterations": iters, "statuses": statuses}


def closed_loop(planner: ChanceConstrainedMPC, step, pairs, max_iterations: int, tol: float, rng) -> dict:
    """§3.4.6: each MPC iteration solves once and runs its plan, stopping early within ``tol`` of the goal."""
    results = []
    N = planner.N
    for x0, goal in zip(*pairs):
        planner.reset()
        x = np.array(x0, dtype=float)
        it, done, failures = 0, np.linalg.norm(x - goal) < tol, 0
        while not done and it < max_iterations:
            it += 1
            for k in range(N):
                u, plan = planner.control(x, goal)
                failures += plan.status in (PlanStatus.FALLBACK, PlanStatus.SAFE_STOP)
                x = step(x, u, rng)
                if np.linalg.norm(x - goal) < tol:
                    done = True
                    break
        results.append({"success": bool(done), "iterations": it, "final": x, "goal": np.asarray(goal),
                        "failures": failures})
    return results


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", default="synthetic", help="'synthetic' or an ExportedSVGP file")
    ap.add_argument("--latent-gp", default=None, help="a train_latent_gp / train_world_model run folder")
    ap.add_argument("--input-shift", type=float, nargs="*", default=None)
    ap.add_argument("--input-scale", type=float, nargs="*", default=None)
    ap.add_argument("--modes", default="fast,exact")
    ap.add_argument("--pairs", type=int, default=20)
    ap.add_argument("--max-iterations", type=int, default=15)
    ap.add_argument("--tolerance", type=float, default=0.1, help="goal tolerance, latent units")
    ap.add_argument("--timing-steps", type=int, default=30)
    ap.add_argument("--horizon", type=int, default=25)
    ap.add_argument("--gain", type=float, default=-0.01, help="diagonal feedback gain K (m/s per latent unit)")
    ap.add_argument("--jit", action="store_true")
    ap.add_argument("--jit-flags", default="-O1")
    ap.add_argument("--cache-dir", default=None)
    ap.add_argument("--inducing", type=int, default=100)
    ap.add_argument("--transitions", type=int, default=1500)
    ap.add_argument("--fit-iterations", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="tiny sizes, to keep the script working in tests")
    args = ap.parse_args(argv)
    if args.quick:
        args.pairs, args.timing_steps, args.horizon = 2, 4, 8
        args.inducing, args.transitions, args.fit_iterations, args.max_iterations = 15, 200, 40, 3
    logging.basicConfig(level=logging.ERROR)
    system = PolarLatentSystem()
    gp = None
    trained = args.latent_gp is not None
    if trained:
        import torch

        from tactrl.models import load_latent_gp
        from tactrl.planning import latent_gp_dynamics

        torch.set_num_threads(1)
        lgp = load_latent_gp(args.latent_gp)
        shift, scale = lgp.input_shift.numpy(), lgp.input_scale.numpy()
        gp = lgp  # model / likelihood / input_shift / input_scale: what gpytorch_rollout_ms needs
        dyn0 = latent_gp_dynamics(lgp)
        exported = None
        emit(figure="model", kind="latent_gp_run", path=str(args.latent_gp), inducing=lgp.num_inducing,
             fingerprint=dyn0.fingerprint[:16])
        # latents the GP saw: the latent part of its inducing inputs, mapped back to latent units
        Z = lgp.model.variational_strategy.base_variational_strategy.inducing_points.detach().double()
        seen = (Z.reshape(-1, Z.shape[-1])[:, :lgp.n_x].numpy() * scale[:lgp.n_x] + shift[:lgp.n_x])
    elif args.model == "synthetic":
        exported, shift, scale, gp = synthetic_model(system, args)

        def step(x, u, rng):
            return system.step(x[None], u[None], rng)[0]
    else:
        exported = ExportedSVGP.load(args.model)
        shift = np.asarray(args.input_shift) if args.input_shift else None
        scale = np.asarray(args.input_scale) if args.input_scale else None
        emit(figure="model", kind="exported", path=args.model, inducing=exported.num_inducing)
    if trained:
        dyn, n_x = dyn0, dyn0.n_x
    else:
        n_x = exported.n_out
        dyn = gp_dynamics(exported, n_x, input_shift=shift, input_scale=scale)
    if args.model != "synthetic" or trained:
        def step(x, u, rng):  # the GP's own predictive distribution is the world
            m = np.asarray(dyn.mean(x, u)).reshape(-1)
            v = np.asarray(dyn.var(x, u)).reshape(-1)
            return m + rng.normal(size=m.shape) * np.sqrt(np.maximum(v, 0))

    ref_wall = ref_cpu = None
    if gp is not None:
        ref_wall, ref_cpu = gpytorch_rollout_ms(gp, args.horizon, x0=seen[0] if trained else None)
        emit(figure="gpytorch_rollout_ms", steps=args.horizon, unit="ms", median_wall=round(ref_wall, 3),
             median_cpu=round(ref_cpu, 3))

    rng = np.random.default_rng(args.seed + 1)
    if trained:  # starts and goals among the latents the GP saw, at least 0.5 latent units apart
        idx = []
        while len(idx) < args.pairs:
            i, j = rng.choice(len(seen), 2, replace=False)
            if np.linalg.norm(seen[i] - seen[j]) > 0.5:
                idx.append((i, j))
        pairs = (np.array([seen[i] for i, _ in idx]), np.array([seen[j] for _, j in idx]))
        x0_t, goal_t = pairs[0][0], pairs[1][0]
    else:
        pairs = system.random_pairs(args.pairs, rng)
        x0_t, goal_t = np.array([-0.5, 0.1]), np.array([0.4, -0.1])
    for mode in [m.strip() for m in args.modes.split(",") if m.strip()]:
        gain = [[args.gain if i == j else 0.0 for j in range(n_x)] for i in range(2)]
        params = dict(mode=mode, horizon=args.horizon, feedback_gain=gain, max_speed_m_per_s=system.max_speed_m_per_s, jit=args.jit, jit_flags=args.jit_flags.split(),
                      cache_dir=args.cache_dir)
        t0 = time.perf_counter()
        planner = ChanceConstrainedMPC(dyn, MPCParams(**params))
        info = planner.compile_info
        parts = [v for v in (info, info.get("propagation")) if v and "compile_s" in v]  # the exact NLP stays in the VM
        emit(figure="build_s", mode=mode, unit="s", value=round(time.perf_counter() - t0, 2), jit=args.jit,
             compile_s=round(sum(float(v["compile_s"]) for v in parts), 2),
             cached=all(v["cached"] for v in parts) if args.jit else None,
             compiled=[Path(v["path"]).name for v in parts])
        t = time_mode(planner, system, step, x0_t, goal_t, args.timing_steps, np.random.default_rng(args.seed))
        for phase, sl in (("cold", slice(0, 1)), ("warm", slice(1, None))):
            for clock in ("wall", "cpu"):
                vals = np.asarray(t[clock][sl])
                if not vals.size:
                    continue
                med, p95 = float(np.median(vals)), float(np.percentile(vals, 95))
                ref = ref_wall if clock == "wall" else ref_cpu
                row = dict(figure="solve_ms", mode=mode, phase=phase, clock=clock, unit="ms", median=round(med, 3),
                           p95=round(p95, 3), n=int(vals.size), jit=args.jit)
                if ref:
                    row.update(reference="gpytorch_rollout_ms", reference_value=round(ref, 3),
                               ratio=round(med / ref, 3))
                emit(**row)
            emit(figure="solver_iterations", mode=mode, phase=phase,
                 median=float(np.median(t["iterations"][sl])) if t["iterations"][sl] else None)
        bad = [s for s in t["statuses"] if s in (PlanStatus.FALLBACK, PlanStatus.SAFE_STOP)]
        # §3.4.6's protocol: every MPC iteration runs its whole plan (receding="plan")
        loop_planner = ChanceConstrainedMPC(dyn, MPCParams(**params, receding="plan"))
        res = closed_loop(loop_planner, step, pairs, args.max_iterations, args.tolerance,
                          np.random.default_rng(args.seed))
        final_err = [float(np.linalg.norm(r["final"] - r["goal"])) for r in res]
        row = dict(figure="closed_loop", mode=mode, receding="plan", pairs=len(res), unit="fraction",
                   success_rate=round(float(np.mean([r["success"] for r in res])), 3),
                   max_iterations=args.max_iterations, tolerance=args.tolerance,
                   median_iterations=float(np.median([r["iterations"] for r in res])),
                   median_final_error_latent=round(float(np.median(final_err)), 4),
                   failed_steps=int(sum(r["failures"] for r in res)), timing_failures=len(bad))
        if args.model == "synthetic" and not trained:
            pol = np.array([system.to_polar(r["final"]) - system.to_polar(r["goal"]) for r in res])
            row.update(median_final_error_d_mm=round(float(np.median(np.abs(pol[:, 0]))) * 1e3, 2),
                       median_final_error_alpha_deg=round(math.degrees(float(np.median(np.abs(pol[:, 1])))), 2))
        emit(**row)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
