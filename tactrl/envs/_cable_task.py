"""The elastic-cable task's interface (dissertation §3.4.1–3.4.2), defined once for its sim env
(:class:`~tactrl.envs.CableEnv`) and its hardware env (:class:`~tactrl.hardware.HardwareEnv`, task ``cable``):
the specs and the assembly of one step's output from plain arrays.

Legend: o_t -> ``"observation"`` ``[260]`` (the marker field flattened, mm), ``("tactile","markers")``
``[130, 2]`` (mm), u_t -> ``"action"`` ``[2]`` (planar gripper velocity, m/s, bounded by ``max_speed``),
d -> ``("state","cable_length")`` (m), alpha -> ``("state","cable_angle")`` (rad), T ->
``("state","cable_tension")`` (N), ``("state","gripper_xy")`` ``[2]`` (m).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch
from torchrl.data import Bounded, Composite, TensorSpec, Unbounded

from ._task import F32, done_spec, f32, finish_output, flag_spec, flags_out, meta_spec, reward_spec, time_out, time_spec

# privileged ground truth ("state", k) -> shape; a hardware env carries the ones its drivers provide
CABLE_STATE_KEYS: dict[str, tuple[int, ...]] = {
    "cable_length": (1,), "cable_angle": (1,), "cable_tension": (1,), "gripper_xy": (2,),
}
CABLE_SAFETY_FLAGS: tuple[str, ...] = ("projected", "clipped", "slipped", "unstable")
CABLE_ACTION_DIM = 2


def cable_specs(
    num_markers: int,
    max_speed_m_per_s: float,
    state_keys: Mapping[str, tuple[int, ...]] | None = None,
    safety_flags: tuple[str, ...] = CABLE_SAFETY_FLAGS,
    wall_time: bool = False,
    pixels_hw: tuple[int, int] | None = None,
    tactile_extra: Mapping[str, TensorSpec] | None = None,
) -> dict[str, TensorSpec]:
    """``{"observation": ..., "action": ..., "reward": ..., "done": ...}`` specs of the cable task.

    Args:
        num_markers: M (130 for the 10 x 13 grid); ``"observation"`` is ``[2M]``.
        max_speed_m_per_s: bound of ``"action"`` and ``("safety","applied_action")``.
        state_keys: the privileged ``("state", k)`` keys present (default: all of :data:`CABLE_STATE_KEYS`;
            ``{}``: none, and no ``"state"`` entry at all).
        safety_flags: the ``("safety", flag)`` ``[1]`` bool flags (the sim's four, plus any a hardware env adds).
        wall_time: add ``("time","wall")`` and ``("time","jitter")`` (hardware).
        pixels_hw: add ``"pixels"`` ``[H, W, 3]`` uint8.
        tactile_extra: further ``("tactile", k)`` specs (e.g. a tracker's ``lost`` flags).
    """
    m = int(num_markers)
    vmax = float(max_speed_m_per_s)
    state_keys = CABLE_STATE_KEYS if state_keys is None else state_keys
    tactile = Composite(markers=Unbounded(shape=(m, 2), dtype=F32))
    for k, spec in (tactile_extra or {}).items():
        tactile[k] = spec
    safety = Composite(applied_action=Bounded(low=-vmax, high=vmax, shape=(2,), dtype=F32),
                       **{f: flag_spec() for f in safety_flags})
    obs = Composite(observation=Unbounded(shape=(2 * m,), dtype=F32), tactile=tactile)
    if state_keys:
        obs["state"] = Composite({k: Unbounded(shape=tuple(s), dtype=F32) for k, s in state_keys.items()})
    obs.update(Composite(safety=safety, time=time_spec(wall_time), meta=meta_spec()))
    if pixels_hw is not None:
        obs["pixels"] = Bounded(low=0, high=255, shape=(int(pixels_hw[0]), int(pixels_hw[1]), 3), dtype=torch.uint8)
    return {"observation": obs, "action": Bounded(low=-vmax, high=vmax, shape=(2,), dtype=F32),
            "reward": reward_spec(), "done": done_spec()}


def cable_observation(
    markers_mm: np.ndarray,
    applied_action: np.ndarray,
    flags: Mapping[str, bool],
    time_s: float,
    episode_seed: int,
    state: Mapping[str, np.ndarray | float] | None = None,
    *,
    reset: bool,
    truncated: bool,
    safety_flags: tuple[str, ...] = CABLE_SAFETY_FLAGS,
    wall_s: float | None = None,
    jitter_s: float | None = None,
    tactile_extra: Mapping[str, np.ndarray | torch.Tensor] | None = None,
    pixels: np.ndarray | None = None,
) -> dict:
    """One step's output of the cable task as a nested dict of tensors (wrap it in a TensorDict).

    Args:
        markers_mm: ``[M, 2]`` marker displacement from the reference frame (mm).
        applied_action: ``[2]`` the velocity actually executed (m/s).
        flags: ``("safety", name)`` values; names in ``safety_flags`` missing here are False.
        time_s: seconds since the episode started; ``wall_s`` / ``jitter_s`` on hardware.
        state: privileged values ``{name: value}`` (scalars become ``[1]``); None or empty: no ``"state"``.
        reset, truncated: the episode flags (``reward`` is added on steps, not on reset).
    """
    markers = f32(markers_mm)
    tactile = {"markers": markers}
    for k, v in (tactile_extra or {}).items():
        tactile[k] = torch.as_tensor(v)
    out = {
        "observation": markers.reshape(-1),
        "tactile": tactile,
        "state": None,  # filled (or dropped) by finish_output: the keys keep the sim's order
        "safety": {"applied_action": f32(applied_action), **flags_out(flags, safety_flags)},
        "time": time_out(time_s, wall_s, jitter_s),
        "meta": {"episode_seed": torch.tensor([int(episode_seed)], dtype=torch.int64)},
    }
    return finish_output(out, state, pixels, reset, truncated)
