"""The flip-demos job behind ``recipes/flip_demos.py`` (dissertation §2.4.3, fig. 2.3): roll out the three
demonstration families on each page size, measure what the BioTacs and the binder markers felt.

Per rollout (BioTac counts at 100 Hz, fingers f, apical-tuft electrodes j in 7..10, steps t):

    max_dpdc       = max_{t,f}   |P_dc[t, f] - P_dc[t-1, f]|           largest 10 ms pressure jump (counts)
    max_pdc_shift  = max_{t,f}   |P_dc[t, f] - P_dc[0, f]|             largest shift from the start (counts): what
                                                                       the apical-tuft plots' P_dc panels show
    max_delectrode = max_{t,f,j} |E_j[t, f] - E_j[t-1, f]|             largest 10 ms electrode jump (counts)
    binder_displacement_mm = D_markers of eq. 2.20 (mm): the y–z distance the binder markers travelled, summed
                             over markers and steps (tactrl.sensors.binder_displacement_mm, the reward's D too)
    max_binder_mm          = 1000 * max_t mean_k |p_k[t] - p_k[0]|       largest mean net offset of the markers
    final_page_angle_deg                                                 spine -> free edge, at the end

``*_late`` variants take the max over t >= late_fraction * move time ("near the end of the move", where §2.4.3
sees warping's snapping spikes), ``*_early`` over t < early_fraction * move time (aggressive yanks).
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from tqdm.auto import tqdm

from ..config import ConfigError
from ..primitives import FAMILIES, DemoParams, Demonstration, TrajectoryPolicy, make_demonstrations
from ..runs import RunDir, guard_run_folder
from ..sensors import APICAL_TUFT, binder_displacement_mm

log = logging.getLogger(__name__)
TUFT = [j - 1 for j in APICAL_TUFT]  # 0-based electrode indices 6..9
METRICS = ("max_dpdc", "max_delectrode", "binder_displacement_mm", "final_page_angle_deg")
# summary.json's "legend": what each per-rollout figure is, with its units (the key names are kept for the
# tests and tools that read them; where a plot shows a different quantity, the legend says so)
METRIC_LEGEND = {
    "max_dpdc": "largest 10 ms jump |P_dc[t] - P_dc[t-1]| over time and both fingers (counts); the plots show the "
                "shift from the start instead: max_pdc_shift",
    "max_pdc_shift": "largest shift |P_dc[t] - P_dc[0]| over time and both fingers (counts): the P_dc panels of "
                     "plots/apical_tuft_<page>.png",
    "max_delectrode": "largest 10 ms jump of an apical-tuft electrode E7-E10, either finger (counts)",
    "binder_displacement_mm": "D_markers of eq. 2.20: y-z distance the binder markers travelled, summed over markers "
                              "and steps (mm)",
    "max_binder_mm": "largest mean net offset of the binder markers from their start (mm): "
                     "plots/binder_displacement.png",
    "final_binder_mm": "mean net offset of the binder markers at the end (mm)",
    "final_page_angle_deg": "page angle, spine -> free edge, at the end (deg)",
    "max_page_angle_deg": "largest page angle during the rollout (deg)",
    "*_late": "the same maximum over t >= 0.5 x move time (near the end of the move)",
    "*_early": "the same maximum over t < 0.3 x move time",
    "*_std": "standard deviation over the family's rollouts (per-family figures are means)",
}


def rollout_demo(env, demo: Demonstration, max_steps: int | None = None) -> TensorDictBase:
    """Play ``demo`` in ``env`` from a fresh reset; the rollout ``[T]`` (T = demo length at the env's rate).

    The demonstration is open loop: its targets at the step times ``t * step_s`` (one step ahead, as
    :class:`~tactrl.primitives.TrajectoryPolicy` emits them) go through the env's fast path
    (:meth:`~tactrl.envs.PageFlipEnv.rollout_targets`, the same physics and touch as ``env.rollout``); an env
    without one is stepped by ``env.rollout`` with the policy."""
    step_s = float(env.world.step_s)
    steps = int(round(float(demo.t_s[-1]) / step_s))
    steps = min(steps, int(env.world.episode_steps)) if max_steps is None else min(steps, int(max_steps))
    policy = TrajectoryPolicy.from_demonstration(demo, lead_s=step_s)
    with torch.no_grad():
        if hasattr(env, "rollout_targets"):
            times = torch.arange(steps, dtype=torch.float64)[:, None] * step_s
            return env.rollout_targets(policy.module(times))
        return env.rollout(steps, policy, break_when_any_done=True)


def flip_traces(rollout: TensorDictBase) -> dict[str, np.ndarray]:
    """Reset + every step: time ``[T+1]`` (s), P_dc ``[T+1, 2]``, tuft electrodes ``[T+1, 2, 4]``, binder (mm)
    ``[T+1]`` (mean net offset over markers), marker track ``binder_yz_m`` ``[T+1, 3, 2]`` (m), page angle
    ``[T+1]`` (deg)."""
    nxt = rollout["next"]

    def cat(key):
        return np.concatenate([rollout[key][:1].numpy(), nxt[key].numpy()], axis=0).astype(np.float64)

    return {
        "t_s": cat(("time", "sim"))[:, 0],
        "pdc": cat(("tactile", "pdc")),
        "tuft": cat(("tactile", "electrodes"))[:, :, TUFT],
        "binder_mm": 1e3 * cat(("state", "binder_markers")).mean(axis=1),
        "binder_yz_m": cat(("state", "binder_marker_yz")),
        "page_angle_deg": np.degrees(cat(("state", "page_angle"))[:, 0]),
    }


def flip_metrics(traces: dict[str, np.ndarray], move_s: float, late_fraction: float = 0.5,
                 early_fraction: float = 0.3) -> dict[str, float]:
    """The per-rollout figures of the module docstring from :func:`flip_traces`."""
    t = traces["t_s"][1:]
    dp = np.abs(np.diff(traces["pdc"], axis=0)).max(axis=1)  # [T]
    de = np.abs(np.diff(traces["tuft"], axis=0)).max(axis=(1, 2))
    late = t >= late_fraction * move_s
    early = t < early_fraction * move_s

    def mx(x, mask):
        return float(x[mask].max()) if mask.any() else 0.0

    angle = traces["page_angle_deg"]
    return {
        "max_dpdc": float(dp.max()),
        "max_pdc_shift": float(np.abs(traces["pdc"] - traces["pdc"][:1]).max()),
        "max_delectrode": float(de.max()),
        "binder_displacement_mm": float(binder_displacement_mm(traces["binder_yz_m"])),
        "max_binder_mm": float(np.nanmax(traces["binder_mm"])),
        "final_page_angle_deg": float(angle[-1]),
        "max_page_angle_deg": float(np.nanmax(angle)),
        "max_dpdc_late": mx(dp, late),
        "max_delectrode_late": mx(de, late),
        "max_dpdc_early": mx(dp, early),
        "max_delectrode_early": mx(de, early),
        "final_binder_mm": float(traces["binder_mm"][-1]),
    }


GROUND_TRUTH_KEYS = (("state", "binder_markers"), ("state", "binder_marker_yz"), ("state", "page_angle"))


def check_ground_truth(env, page: str) -> None:
    """The figures need the binder markers and the page angle: ``ValueError`` naming the env and the missing
    ``("state", ...)`` keys when ``env`` lacks them (a robot without motion capture: ``env=hardware_page``)."""
    have = set(env.observation_spec.keys(True, True))
    missing = [k for k in GROUND_TRUTH_KEYS if k not in have]
    if missing:
        raise ConfigError(f"env: flip_demos measures the binder and the page from ground truth: env "
                         f"{type(env).__name__} (page {page!r}) lacks {missing}; on a robot a driver must provide "
                         f"them (RobotDriver.state_keys, e.g. motion capture)")


def run_family(env, family: str, n: int, seed: int, demo_params: DemoParams | None = None,
               bar: Any | None = None, recorder: Any | None = None
               ) -> tuple[list[dict[str, float]], list[dict[str, np.ndarray]]]:
    """``n`` rollouts of ``family`` in ``env``; per-rollout metrics and traces (each rollout an episode of
    ``recorder``, a :class:`tactrl.record.Recorder`, when given)."""
    demos = make_demonstrations(family, n, env.geometry, env.arm, seed=seed, params=demo_params)
    rows, traces = [], []
    for demo in demos:
        rollout = rollout_demo(env, demo)
        if recorder is not None:
            recorder.write(rollout)
            recorder.end_episode()
        tr = flip_traces(rollout)
        rows.append(flip_metrics(tr, demo.move_s))
        traces.append(tr)
        if bar is not None:
            bar.update(1)
    return rows, traces


def _demo_params(cfg: DictConfig | dict | None) -> DemoParams:
    if cfg is None:
        return DemoParams()
    d = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else dict(cfg)
    try:
        return DemoParams(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items()})
    except (TypeError, ValueError) as err:  # an unknown or out-of-range field: name the key
        raise ConfigError(f"flip.demos: {str(err).replace('DemoParams.', 'flip.demos.')}") from err


def flip_demos_run(cfg: DictConfig, run_dir: str | Path) -> dict[str, Any]:
    """Run the flip-demos recipe in ``run_dir``; returns (and writes) ``summary.json``."""
    from ..viz import plot_binder_displacement, plot_tuft_traces

    from ..config import instantiate_env, validate_recorder, validate_seed

    validate_seed(cfg)
    if cfg.get("recorder") is not None:
        validate_recorder(cfg.recorder)
    c = cfg.flip
    pages, families, n = list(c.pages), list(c.families), int(c.rollouts)
    if not families or set(families) - set(FAMILIES):
        raise ConfigError(f"flip.families: expected some of {list(FAMILIES)}, got {families}")
    if not pages or set(pages) - {"small", "large"}:
        raise ConfigError(f"flip.pages: expected some of ['small', 'large'], got {pages}")
    if n < 1:
        raise ConfigError(f"flip.rollouts: expected a number of rollouts >= 1, got {n}")
    run = RunDir(run_dir)
    guard_run_folder(run.root, "flip_demos", {"metrics", "plots", "recordings", "summary.json"})  # it never resumes
    demo_params = _demo_params(c.get("demos"))
    logger = run.logger(cfg.logger.kind)
    summary: dict[str, Any] = {"seed": int(cfg.seed), "rollouts": n, "pages": pages, "families": families,
                               "legend": dict(METRIC_LEGEND)}
    all_traces: dict[str, dict[str, list]] = {}
    start = time.perf_counter()
    sim_s = 0.0
    bar = tqdm(total=len(pages) * len(families) * n, desc="flip demos", unit="rollout", disable=not bool(c.progress))
    step = 0
    try:
        for pi, page in enumerate(pages):
            env_seed = int(cfg.seed) + 1000 * pi
            env = instantiate_env(cfg.env, page=page, seed=env_seed)
            try:
                check_ground_truth(env, page)
            except ValueError:
                env.close()
                raise
            summary.setdefault("params", {})[page] = env.params_dict()
            all_traces[page] = {}
            recorder = None
            try:
                recorder = _page_recorder(cfg, run, env, page, env_seed)
                for fi, family in enumerate(families):
                    rows, traces = run_family(env, family, n, seed=int(cfg.seed) * 7919 + 100 * pi + fi,
                                              demo_params=demo_params, bar=bar, recorder=recorder)
                    all_traces[page][family] = traces
                    sim_s += sum(float(tr["t_s"][-1]) for tr in traces)
                    for i, row in enumerate(rows):
                        for k, v in row.items():
                            logger.log_scalar(f"{page}/{family}/{k}", v, step=step)
                        step += 1
                    keys = rows[0].keys()
                    fam = {k: float(np.mean([r[k] for r in rows])) for k in keys}
                    fam.update({f"{k}_std": float(np.std([r[k] for r in rows])) for k in METRICS})
                    fam["rollouts"] = len(rows)
                    summary.setdefault(page, {})[family] = fam
                    log.info("%s/%s: %s", page, family, {k: round(fam[k], 2) for k in METRICS})
            finally:
                if recorder is not None:
                    summary.setdefault("recordings", {})[page] = str(recorder.path)
                    recorder.close()
                env.close()
    finally:
        bar.close()
    wall = time.perf_counter() - start
    summary.update(wall_seconds=wall, sim_seconds=sim_s, realtime_factor=sim_s / wall if wall > 0 else float("nan"))
    for page in pages:
        plot_tuft_traces(all_traces[page], run.plots / f"apical_tuft_{page}.png", title=f"{page} page")
    plot_binder_displacement(all_traces, run.plots / "binder_displacement.png")
    run.write_summary(summary)
    log.info("flip demos: %d rollouts (%.0f sim s) in %.1f s wall -> %s", step, sim_s, wall, run.root)
    return summary


def _page_recorder(cfg: DictConfig, run: RunDir, env, page: str, env_seed: int):
    """``recordings/<stem>_<page>.mcap`` for ``recorder.kind == "mcap"``, else None. The embedded config
    names the env exactly as built here (page, seed), so a replay rebuilds the same world and sensors."""
    from ._run import open_configured_recorder

    rc = cfg.get("recorder")
    stem = Path(str((rc.get("file") if rc is not None else None) or "flip_demos.mcap"))
    config = OmegaConf.to_container(cfg, resolve=True)
    config["env"].update(page=page, seed=env_seed)
    return open_configured_recorder(rc, run.recordings, file=f"{stem.stem}_{page}{stem.suffix or '.mcap'}",
                                    config=config, params=env.params_dict(), env=env)
