"""The cable mission end to end behind ``recipes/cable_pipeline.py`` (dissertation ch. 3): collect (§3.4.2) ->
RSSM world model (§3.4.4) -> latent SVGP (§3.4.4) -> closed-loop MPC from touch (§3.4.6).

Each stage is the job a single recipe runs, on a config composed by Hydra from that recipe's own config
(``conf/collect.yaml``, ``conf/train_world_model.yaml``, ``conf/train_latent_gp.yaml``, ``conf/run_mpc.yaml``)
with the pipeline's per-stage overrides, the seed and the wiring between stages (the buffer, the
checkpoints). Every stage's config is composed and checked before the first stage runs, so a misspelt key
fails at start. Stages run in sub-folders of the pipeline's run folder; ``checkpoints/pipeline.json`` records
the finished ones, which a ``resume=true`` skips; an unfinished stage resumes from its own checkpoints.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any, Callable

from omegaconf import DictConfig, OmegaConf

from ..config import ConfigError, validate_seed
from ..runs import RunDir, atomic_write_json, guard_run_folder

log = logging.getLogger(__name__)

STAGES = ("collect", "world_model", "latent_gp", "mpc")
RECIPES = {"collect": "collect", "world_model": "train_world_model", "latent_gp": "train_latent_gp", "mpc": "run_mpc"}
STATE_FILE = "pipeline.json"


def _wiring(stage: str, root: Path, seed: int, resume: bool) -> list[str]:
    base = [f"seed={seed}", f"resume={str(resume).lower()}"]
    if stage == "world_model":
        return [*base, "model=rssm", f"data.buffer={root / 'collect' / 'buffer'}"]
    if stage == "latent_gp":
        return [*base, f"checkpoint={root / 'world_model'}"]
    if stage == "mpc":
        return [*base, f"checkpoint={root / 'world_model'}", f"latent_gp_run={root / 'latent_gp'}"]
    return base


def compose_stage(stage: str, overrides: list[str], root: Path, seed: int, resume: bool) -> DictConfig:
    """The config of ``stage``: its recipe's config with ``overrides`` and the pipeline's wiring (which wins)."""
    from hydra import compose
    from hydra.core.global_hydra import GlobalHydra

    if not GlobalHydra.instance().is_initialized():
        raise RuntimeError("cable_pipeline_run composes its stages with Hydra: call it from a Hydra app "
                           "(recipes/cable_pipeline.py) or inside hydra.initialize_config_dir(<repo>/conf)")
    wired = _wiring(stage, root, seed, resume)
    wired_keys = {w.split("=", 1)[0] for w in wired}
    for o in overrides:
        if o.split("=", 1)[0].lstrip("+~") in wired_keys:
            raise ConfigError(f"{stage}: {o!r} sets a key the pipeline wires itself ({sorted(wired_keys)})")
    try:
        return compose(config_name=RECIPES[stage], overrides=[*overrides, *wired])
    except Exception as err:  # hydra's errors name the key; say which stage's overrides they came from
        raise ConfigError(f"{stage}: {err}") from err


def cable_pipeline_run(cfg: DictConfig, run_dir: str | Path,
                       jobs: dict[str, Callable[[DictConfig, Path], dict]] | None = None) -> dict[str, Any]:
    """Run the four stages in ``run_dir``; returns (and writes) ``summary.json`` with each stage's headline
    figures, wall and CPU seconds. ``jobs`` maps stage names to the job functions (default: the recipes' own)."""
    from ._mpc_run import run_mpc_run
    from ._run import collect_run
    from ._world_models import train_latent_gp_run, train_world_model_run

    jobs = jobs or {"collect": collect_run, "world_model": train_world_model_run,
                    "latent_gp": train_latent_gp_run, "mpc": run_mpc_run}
    c = OmegaConf.to_container(cfg, resolve=True)
    validate_seed(c)
    run = RunDir(run_dir)
    guard_run_folder(run.root, "cable_pipeline", {*STAGES, "checkpoints", "summary.json"}, [STATE_FILE], bool(c["resume"]))
    root = run.root.resolve()
    seed, resume = int(c["seed"]), bool(c["resume"])
    state_path = run.checkpoints / STATE_FILE
    state: dict[str, Any] = {"finished": {}}
    if state_path.is_file():
        import json

        if not resume:
            raise FileExistsError(f"{state_path} exists: pass resume=true to continue this pipeline, or run in a "
                                  "new folder")
        state = json.loads(state_path.read_text())
    composed = {s: compose_stage(s, list(c["stages"][s] or []), root, seed, resume=resume and s not in state["finished"]
                                 and (root / s).exists()) for s in STAGES}
    summary: dict[str, Any] = {"seed": seed, "run_dir": str(root), "stages": {}}
    t0, cpu0 = time.perf_counter(), time.process_time()
    for s in STAGES:
        folder = root / s
        if s in state["finished"]:
            log.info("pipeline: %s finished before, skipped (%s)", s, folder)
            summary["stages"][s] = {**state["finished"][s], "skipped": True}
            continue
        if folder.exists() and any(folder.iterdir()) and not resume:
            raise FileExistsError(f"{folder} exists: pass resume=true to continue this pipeline, or run in a new folder")
        folder.mkdir(parents=True, exist_ok=True)
        hydra_dir = folder / ".hydra"
        hydra_dir.mkdir(exist_ok=True)
        OmegaConf.save(composed[s], hydra_dir / "config.yaml")
        log.info("pipeline: %s -> %s", s, folder)
        s0, sc0 = time.perf_counter(), time.process_time()
        stage_summary = jobs[s](composed[s], folder)
        record = {"run_dir": str(folder), "wall_seconds": time.perf_counter() - s0,
                  "cpu_seconds": time.process_time() - sc0, **_headline(s, stage_summary)}
        state["finished"][s] = record
        atomic_write_json(state_path, state)
        summary["stages"][s] = record
    summary["wall_seconds"] = time.perf_counter() - t0
    summary["cpu_seconds"] = time.process_time() - cpu0
    mpc = summary["stages"]["mpc"]
    for k in ("success_rate", "episodes", "median_iterations", "final_error", "solve_ms"):
        summary[k] = mpc.get(k)
    summary["open_first"] = [str(root / "mpc" / "plots" / "latent_plans.png"),
                             str(root / "mpc" / "plots" / "plan_consistency.png"),
                             str(root / "world_model" / "plots" / "latent_space.png"),
                             str(root / "mpc" / "recordings" / "run_mpc.mcap")]
    run.write_summary(summary)
    log.info("pipeline: MPC success %s over %s episodes in %.0f s -> %s", summary["success_rate"], summary["episodes"],
             summary["wall_seconds"], root)
    return summary


def _headline(stage: str, s: dict) -> dict[str, Any]:
    if stage == "collect":
        return {k: s.get(k) for k in ("episodes", "pairs", "buffer_dir")}
    if stage in ("world_model", "latent_gp"):
        return {"validation": s.get("validation"), **({"latent_gp": s["latent_gp"]} if "latent_gp" in s else {})}
    return {k: s.get(k) for k in ("success_rate", "episodes", "median_iterations", "final_error", "solve_ms",
                                  "plan_consistency", "recording")}
