"""A learned nominal flip as files in its flip_nominal run folder, and loading it back for adaptation.

``<run>/skill.json`` (written atomically at the end of a flip_nominal run):

- ``kind: "flip_nominal"``, ``page``, ``sensor_seed``, ``step_s``, ``steps``;
- ``dmp``: the learned DMP (:meth:`tactrl.primitives.DMP.state_dict`: weights = the final search mean, start,
  goal, tau, constants, joint limits); ``goal_pose``: the gripper's (y, z, phi) at the goal;
- ``moments``: first and second moments of the tared tuft features over every rollout of the learning run
  (:class:`tactrl.rewards.FeatureMoments`): §2.4.6's normalisation data, "sensing traces collected from the
  nominal trajectory learning experiments";
- ``traces``: ``traces/final.npz`` — P_dc ``[R, T+1, 2]`` and electrodes ``[R, T+1, 2, 19]`` of the evaluation
  rollouts of the final policy: the nominal tactile traces of §2.4.5.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..primitives import DMP
from ..rewards import FeatureMoments
from ..runs import atomic_write_bytes, atomic_write_json
from ._errors import LearningError

SKILL_FILE = "skill.json"


@dataclass
class NominalSkill:
    """A flip_nominal run's result, loaded (see the module docstring)."""

    run_dir: Path
    page: str
    sensor_seed: int
    step_s: float
    steps: int
    dmp: DMP
    goal_pose: np.ndarray
    moments: FeatureMoments
    pdc: np.ndarray
    electrodes: np.ndarray
    config: dict


def save_traces(path: Path, **arrays: np.ndarray) -> Path:
    """An ``.npz`` of float32 arrays, written atomically."""
    import io

    buf = io.BytesIO()
    np.savez_compressed(buf, **{k: np.asarray(v, dtype=np.float32) for k, v in arrays.items()})
    return atomic_write_bytes(path, buf.getvalue())


def write_skill(run_dir: Path, page: str, sensor_seed: int, step_s: float, steps: int, dmp: DMP,
                goal_pose: np.ndarray, moments: FeatureMoments, traces_file: str, config: dict) -> Path:
    return atomic_write_json(Path(run_dir) / SKILL_FILE, {
        "kind": "flip_nominal", "page": page, "sensor_seed": int(sensor_seed), "step_s": float(step_s),
        "steps": int(steps), "dmp": dmp.state_dict(), "goal_pose": np.asarray(goal_pose).tolist(),
        "moments": moments.state_dict(), "traces": traces_file, "config": config})


def load_skill(run_dir: str | Path, key: str = "nominal") -> NominalSkill:
    """The nominal of a finished flip_nominal run folder; a :class:`LearningError` naming ``key`` and the folder
    when it is missing, unfinished or made by another recipe."""
    root = Path(run_dir)
    if not root.is_dir():
        raise LearningError(f"{key}={run_dir}: no such run folder (give a flip_nominal run folder)", key)
    path = root / SKILL_FILE
    if not path.is_file():
        hydra_cfg = root / ".hydra" / "config.yaml"
        what = "an unfinished flip_nominal run" if (root / "checkpoints" / "search.pt").is_file() else \
            ("a run of another recipe" if hydra_cfg.is_file() else "not a run folder")
        raise LearningError(f"{key}={run_dir}: no {SKILL_FILE} there ({what}); give the folder of a finished "
                            "flip_nominal run", key)
    try:
        d = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise LearningError(f"{key}={run_dir}: {SKILL_FILE} is unreadable ({err})", key) from err
    if d.get("kind") != "flip_nominal":
        raise LearningError(f"{key}={run_dir}: {SKILL_FILE} is of kind {d.get('kind')!r}, expected 'flip_nominal'", key)
    traces = root / d["traces"]
    if not traces.is_file():
        raise LearningError(f"{key}={run_dir}: the nominal traces {traces} are missing", key)
    with np.load(traces) as z:
        pdc, electrodes = z["pdc"].astype(np.float64), z["electrodes"].astype(np.float64)
    return NominalSkill(run_dir=root, page=str(d["page"]), sensor_seed=int(d["sensor_seed"]), step_s=float(d["step_s"]),
                        steps=int(d["steps"]), dmp=DMP.from_state_dict(d["dmp"]), goal_pose=np.asarray(d["goal_pose"]),
                        moments=FeatureMoments.from_state_dict(d["moments"]), pdc=pdc, electrodes=electrodes,
                        config=d.get("config", {}))
