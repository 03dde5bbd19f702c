"""The page-flipping task's interface (dissertation §2.4.3, §2.5.1), defined once for its sim env
(:class:`~tactrl.envs.PageFlipEnv`) and its hardware env (:class:`~tactrl.hardware.HardwareEnv`, task ``page``):
the specs and the assembly of one step's output from plain arrays.

Legend: q -> ``("joints","pos")`` ``[3]`` (J2, J4, J6, rad), q' -> ``("joints","vel")`` (rad/s), u_t ->
``"action"`` ``[3]`` (joint position targets, rad, inside the joint limits), P_dc, P_ac, E, T_dc, T_ac ->
``("tactile", pdc | pac | electrodes | tdc | tac)`` (12-bit counts, fingers (top, bottom)), D_markers ->
``("state","binder_markers")`` ``[3]`` (m), ``("state","page_angle")`` ``[1]`` (rad),
``("state","pinch_pos")`` ``[3]`` (y, z m, phi rad).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch
from torchrl.data import Bounded, Composite, TensorSpec, Unbounded

from ..sensors import BioTacModel
from ._task import F32, done_spec, f32, finish_output, flag_spec, flags_out, meta_spec, reward_spec, time_out, time_spec

FINGERS = ("top", "bottom")  # named by where they are at home (above / below the page)
JOINTS = ("J2", "J4", "J6")
NUM_ELECTRODES = BioTacModel.num_electrodes  # 19
PAC_SAMPLES = BioTacModel.pac_samples  # 22 per 10 ms step: 2200 Hz
COUNTS_MAX = 4095.0  # 12-bit counts
PAGE_TACTILE_KEYS: dict[str, tuple[int, ...]] = {
    "pdc": (len(FINGERS),), "pac": (len(FINGERS), PAC_SAMPLES), "electrodes": (len(FINGERS), NUM_ELECTRODES),
    "tdc": (len(FINGERS),), "tac": (len(FINGERS),),
}
PAGE_STATE_KEYS: dict[str, tuple[int, ...]] = {"binder_markers": (3,), "page_angle": (1,), "pinch_pos": (3,)}
PAGE_SAFETY_FLAGS: tuple[str, ...] = ("clipped", "unstable")
PAGE_ACTION_DIM = 3


def page_specs(
    joint_limits_rad: np.ndarray,
    state_keys: Mapping[str, tuple[int, ...]] | None = None,
    safety_flags: tuple[str, ...] = PAGE_SAFETY_FLAGS,
    wall_time: bool = False,
    pixels_hw: tuple[int, int] | None = None,
) -> dict[str, TensorSpec]:
    """``{"observation": ..., "action": ..., "reward": ..., "done": ...}`` specs of the page task.

    Args:
        joint_limits_rad: ``[3, 2]`` (low, high) per joint: bounds of ``"action"`` and ``applied_action``.
        state_keys: privileged ``("state", k)`` keys present (default: all of :data:`PAGE_STATE_KEYS`; ``{}``: none).
        safety_flags: the ``("safety", flag)`` ``[1]`` bool flags.
        wall_time: add ``("time","wall")`` and ``("time","jitter")`` (hardware).
        pixels_hw: add ``"pixels"`` ``[H, W, 3]`` uint8.
    """
    lim = torch.as_tensor(np.asarray(joint_limits_rad, dtype=np.float32))
    state_keys = PAGE_STATE_KEYS if state_keys is None else state_keys
    counts = lambda shape: Bounded(low=0.0, high=COUNTS_MAX, shape=shape, dtype=F32)  # noqa: E731
    obs = Composite(
        tactile=Composite({k: counts(s) for k, s in PAGE_TACTILE_KEYS.items()}),
        joints=Composite(pos=Unbounded(shape=(3,), dtype=F32), vel=Unbounded(shape=(3,), dtype=F32)),
    )
    if state_keys:
        obs["state"] = Composite({k: Unbounded(shape=tuple(s), dtype=F32) for k, s in state_keys.items()})
    obs.update(Composite(
        safety=Composite(applied_action=Bounded(low=lim[:, 0], high=lim[:, 1], shape=(3,), dtype=F32),
                         **{f: flag_spec() for f in safety_flags}),
        time=time_spec(wall_time),
        meta=meta_spec(),
    ))
    if pixels_hw is not None:
        obs["pixels"] = Bounded(low=0, high=255, shape=(int(pixels_hw[0]), int(pixels_hw[1]), 3), dtype=torch.uint8)
    return {"observation": obs, "action": Bounded(low=lim[:, 0], high=lim[:, 1], shape=(3,), dtype=F32),
            "reward": reward_spec(), "done": done_spec()}


def page_observation(
    tactile: Mapping[str, np.ndarray],
    joint_pos: np.ndarray,
    joint_vel: np.ndarray,
    applied_action: np.ndarray,
    flags: Mapping[str, bool],
    time_s: float,
    episode_seed: int,
    state: Mapping[str, np.ndarray | float] | None = None,
    *,
    reset: bool,
    truncated: bool,
    safety_flags: tuple[str, ...] = PAGE_SAFETY_FLAGS,
    wall_s: float | None = None,
    jitter_s: float | None = None,
    pixels: np.ndarray | None = None,
) -> dict:
    """One step's output of the page task as a nested dict of tensors (wrap it in a TensorDict).

    Args:
        tactile: ``{pdc [2], pac [2, 22], electrodes [2, 19], tdc [2], tac [2]}`` counts.
        joint_pos, joint_vel: ``[3]`` (rad, rad/s).
        applied_action: ``[3]`` the joint targets actually sent (rad).
        flags: ``("safety", name)`` values; names in ``safety_flags`` missing here are False.
        state: privileged values ``{name: value}``; None or empty: no ``"state"``.
    """
    out = {
        "tactile": {k: f32(tactile[k]) for k in PAGE_TACTILE_KEYS},
        "joints": {"pos": f32(joint_pos), "vel": f32(joint_vel)},
        "state": None,  # filled (or dropped) by finish_output: the keys keep the sim's order
        "safety": {"applied_action": f32(applied_action), **flags_out(flags, safety_flags)},
        "time": time_out(time_s, wall_s, jitter_s),
        "meta": {"episode_seed": torch.tensor([int(episode_seed)], dtype=torch.int64)},
    }
    return finish_output(out, state, pixels, reset, truncated)
