"""What every tactrl task shares, sim and hardware envs alike: the common spec pieces and the one mechanism that
turns an observation *frame* into TorchRL outputs.

A frame is one observation as a flat dict ``{key tuple: numpy value}`` (e.g. ``("tactile","pdc"): [2]``,
``("safety","clipped"): bool``, ``("pixels",): [H, W, 3]``), built by a task module (:mod:`._cable_task`,
:mod:`._page_task`) from plain arrays. Its values are cast into the observation spec's leaves
(:func:`observation_leaves`) by numpy assignment, the same cast whether one frame becomes one step's output
(:func:`step_output`) or many frames are written row by row into preallocated buffers (:func:`frame_buffers`,
:func:`write_frame`: a fast rollout path), so both paths agree bit for bit.

Keys (DESIGN §4): ``("time","sim")`` ``[1]`` float64 s since the episode started (on hardware: the nominal
tick time, steps x period), ``("time","wall")`` ``[1]`` float64 Unix s and ``("time","jitter")`` ``[1]``
float64 s (observation time minus its nominal tick) on hardware only, ``("meta","episode_seed")`` ``[1]``
int64, ``reward`` ``[1]`` float32, ``done`` / ``terminated`` / ``truncated`` ``[1]`` bool.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict
from torchrl.data import Binary, Bounded, Composite, TensorSpec, Unbounded

F32, F64 = torch.float32, torch.float64

Key = tuple[str, ...]
Leaves = dict[Key, tuple[tuple[int, ...], np.dtype]]
Frame = dict[Key, Any]


# ---------------------------------------------------------------------- spec pieces
def flag_spec() -> Binary:
    """A ``[1]`` bool flag."""
    return Binary(n=1, shape=(1,), dtype=torch.bool)


def time_spec(wall: bool = False) -> Composite:
    """``("time", ...)``: ``sim`` always; ``wall`` and ``jitter`` on hardware."""
    spec = Composite(sim=Unbounded(shape=(1,), dtype=F64))
    if wall:
        spec["wall"] = Unbounded(shape=(1,), dtype=F64)
        spec["jitter"] = Unbounded(shape=(1,), dtype=F64)
    return spec


def meta_spec() -> Composite:
    return Composite(episode_seed=Unbounded(shape=(1,), dtype=torch.int64))


def done_spec() -> Composite:
    return Composite(done=flag_spec(), terminated=flag_spec(), truncated=flag_spec())


def reward_spec() -> Unbounded:
    return Unbounded(shape=(1,), dtype=F32)


def state_spec(state_keys: Mapping[str, Sequence[int]], canonical: Mapping[str, tuple[int, ...]]) -> Composite:
    """``("state", k)`` float32 specs: the task's ``canonical`` keys first, in their order (the sim env's), then any
    others in the order given. A canonical key must keep its canonical shape (``ValueError`` naming it)."""
    given = {k: tuple(int(n) for n in s) for k, s in state_keys.items()}
    for k, s in given.items():
        if k in canonical and s != canonical[k]:
            raise ValueError(f"state key {k!r} must have shape {list(canonical[k])} (as in the sim env), got {list(s)}")
    order = [k for k in canonical if k in given] + [k for k in given if k not in canonical]
    return Composite({k: Unbounded(shape=given[k], dtype=F32) for k in order})


def task_spec_tail(obs: Composite, applied: Bounded, safety_flags: Sequence[str], wall_time: bool,
                   pixels_hw: tuple[int, int] | None) -> Composite:
    """Append what every task's observation spec ends with: ``safety`` (``applied_action`` and the flags),
    ``time``, ``meta`` and, with ``pixels_hw``, ``"pixels"`` ``[H, W, 3]`` uint8."""
    obs.update(Composite(
        safety=Composite(applied_action=applied, **{f: flag_spec() for f in safety_flags}),
        time=time_spec(wall_time),
        meta=meta_spec(),
    ))
    if pixels_hw is not None:
        obs["pixels"] = Bounded(low=0, high=255, shape=(int(pixels_hw[0]), int(pixels_hw[1]), 3), dtype=torch.uint8)
    return obs


def task_specs(obs: Composite, action: TensorSpec) -> dict[str, TensorSpec]:
    """``{"observation", "action", "reward", "done"}``: what an env assigns to its four spec attributes."""
    return {"observation": obs, "action": action, "reward": reward_spec(), "done": done_spec()}


# ---------------------------------------------------------------------- frames
def frame_tail(frame: Frame, applied_action: Any, flags: Mapping[str, Any], safety_flags: Sequence[str],
               time_s: float, episode_seed: int, wall_s: float | None = None, jitter_s: float | None = None,
               pixels: np.ndarray | None = None) -> Frame:
    """Add the entries every task's frame ends with (see :func:`task_spec_tail`) to ``frame``, in place.

    ``flags``: ``("safety", name)`` values (bool or ``[1]`` bool); names in ``safety_flags`` missing there are
    False. ``wall_s`` / ``jitter_s``: hardware only (``jitter_s`` None -> 0)."""
    frame[("safety", "applied_action")] = applied_action
    for name in safety_flags:
        frame[("safety", name)] = flags.get(name, False)
    frame[("time", "sim")] = time_s
    if wall_s is not None:
        frame[("time", "wall")] = wall_s
        frame[("time", "jitter")] = 0.0 if jitter_s is None else jitter_s
    frame[("meta", "episode_seed")] = episode_seed
    if pixels is not None:
        frame[("pixels",)] = pixels
    return frame


def observation_leaves(spec: Composite) -> Leaves:
    """Every leaf of an observation spec, in the spec's order: key tuple -> (shape, numpy dtype)."""
    out = {}
    for key in spec.keys(True, True):
        key = key if isinstance(key, tuple) else (key,)
        leaf = spec[key]
        out[key] = (tuple(leaf.shape), torch.empty((), dtype=leaf.dtype).numpy().dtype)
    return out


def frame_buffers(leaves: Leaves, rows: int) -> dict[Key, np.ndarray]:
    """Uninitialised numpy buffers ``[rows, *shape]`` for :func:`write_frame`, one per leaf."""
    return {key: np.empty((rows, *shape), dtype=dtype) for key, (shape, dtype) in leaves.items()}


def write_frame(buffers: dict[Key, np.ndarray], row: int, frame: Frame) -> None:
    """Cast ``frame`` into row ``row`` of ``buffers`` (numpy assignment, as :func:`assemble_observation`)."""
    try:
        for key, buf in buffers.items():
            buf[row] = frame[key]
    except KeyError as err:
        raise _missing(err) from None


def assemble_observation(frame: Frame, leaves: Leaves) -> dict:
    """One frame -> a nested dict of tensors in the spec's shapes, dtypes and key order.

    Values are cast exactly as :func:`write_frame` casts them into a rollout's buffers (numpy assignment), so a
    step-by-step rollout and a buffered one agree bit for bit."""
    flat = {}
    try:
        for key, (shape, dtype) in leaves.items():
            arr = np.empty(shape, dtype=dtype)
            arr[...] = frame[key]
            flat[key] = torch.from_numpy(arr)
    except KeyError as err:
        raise _missing(err) from None
    return nest(flat)


def _missing(err: KeyError) -> KeyError:
    return KeyError(f"observation frame has no value for spec key {err.args[0]!r}")


def nest(flat: Mapping[Key, Any]) -> dict:
    """``{("a","b"): v}`` -> ``{"a": {"b": v}}`` (keys in the order given)."""
    out: dict = {}
    for key, value in flat.items():
        node = out
        for part in key[:-1]:
            node = node.setdefault(part, {})
        node[key[-1]] = value
    return out


def episode_flags(out: dict, reset: bool, truncated: bool) -> dict:
    """Add ``reward`` (zero: the worlds define no task reward), ``terminated``, ``truncated``, ``done``."""
    if not reset:
        out["reward"] = torch.zeros(1, dtype=F32)
    out["terminated"] = torch.zeros(1, dtype=torch.bool)
    out["truncated"] = torch.tensor([bool(truncated) and not reset])
    out["done"] = out["truncated"].clone()
    return out


def step_output(frame: Frame, leaves: Leaves, *, reset: bool, truncated: bool,
                device: str | torch.device = "cpu") -> TensorDict:
    """One reset / step output of an env: the frame assembled in the spec's leaves, plus the episode flags."""
    out = episode_flags(assemble_observation(frame, leaves), reset, truncated)
    return TensorDict(out, batch_size=[], device=device)
