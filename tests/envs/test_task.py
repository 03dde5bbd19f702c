"""The one spec / observation-frame mechanism of tactrl/envs/_task.py that the sim envs (step path and
PageFlipEnv's fast path) and HardwareEnv share."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tactrl.envs import (
    CABLE_STATE_KEYS, PAGE_STATE_KEYS, PAGE_TACTILE_KEYS, CableEnv, CableWorldParams, PageFlipEnv, PageWorldParams,
    cable_frame, cable_specs, observation_leaves, page_frame, page_specs, step_output,
)
from tactrl.envs._task import assemble_observation, frame_buffers, write_frame


def random_page_frame(rng: np.random.Generator, wall: bool = False) -> dict:
    """A page frame of float64 values (not exactly representable in float32) in every leaf's shape."""
    tactile = {k: rng.uniform(0, 4095, size=s) for k, s in PAGE_TACTILE_KEYS.items()}
    state = {k: rng.normal(size=s) for k, s in PAGE_STATE_KEYS.items()}
    state["page_angle"] = float(rng.normal())  # a scalar fills [1]
    return page_frame(tactile, rng.normal(size=3), rng.normal(size=3), rng.uniform(-1, 1, size=3),
                      {"clipped": True, "unstable": np.array([False])}, float(rng.uniform(0, 5)), 42, state,
                      wall_s=1.7e9 + rng.uniform() if wall else None, jitter_s=1e-4 if wall else None)


def flat(d: dict, prefix: tuple = ()) -> dict:
    out = {}
    for k, v in d.items():
        out.update(flat(v, prefix + (k,)) if isinstance(v, dict) else {prefix + (k,): v})
    return out


def test_page_state_keys_are_the_sim_envs_and_include_the_binder_marker_displacements():
    env = PageFlipEnv(world=PageWorldParams(episode_steps=2))
    try:
        state = env.observation_spec["state"]
        assert {k: tuple(state[k].shape) for k in state.keys()} == PAGE_STATE_KEYS  # same keys, order, shapes
        assert PAGE_STATE_KEYS["binder_marker_yz"] == (3, 2)
        assert set(env.reset()["state"].keys()) == set(PAGE_STATE_KEYS)
    finally:
        env.close()


@pytest.mark.parametrize("wall", [False, True])
def test_a_frame_written_into_buffers_equals_its_step_output_bit_for_bit(wall):
    spec = page_specs(np.array([[-2.0, 2.0]] * 3), wall_time=wall)["observation"]
    leaves = observation_leaves(spec)
    frames = [random_page_frame(np.random.default_rng(s), wall) for s in range(3)]
    buffers = frame_buffers(leaves, len(frames))
    for row, frame in enumerate(frames):
        write_frame(buffers, row, frame)
    for row, frame in enumerate(frames):
        out = flat(assemble_observation(frame, leaves))
        assert list(out) == list(leaves)  # the spec's key order
        for key, (shape, dtype) in leaves.items():
            assert out[key].shape == shape and out[key].numpy().dtype == dtype, key
            assert torch.equal(out[key], torch.from_numpy(buffers[key][row])), key
    # the cast is numpy's float64 -> float32 rounding, and the spec's dtypes are the ones the envs hand out
    f = frames[0]
    np.testing.assert_array_equal(buffers[("tactile", "pac")][0], f[("tactile", "pac")].astype(np.float32))
    assert buffers[("time", "sim")].dtype == np.float64 and buffers[("safety", "clipped")].dtype == np.bool_
    td = step_output(frames[0], leaves, reset=False, truncated=True)
    assert spec.is_in(td.select(*spec.keys(True, True)))
    assert td["truncated"].item() and td["done"].item() and not td["terminated"].item()
    assert td["reward"].shape == (1,) and td["reward"].item() == 0.0


def test_when_a_frame_lacks_a_spec_key_expect_a_key_error_naming_it_on_both_paths():
    leaves = observation_leaves(page_specs(np.array([[-2.0, 2.0]] * 3))["observation"])
    frame = random_page_frame(np.random.default_rng(0))
    del frame[("state", "binder_marker_yz")]
    with pytest.raises(KeyError, match=r"binder_marker_yz"):
        assemble_observation(frame, leaves)
    with pytest.raises(KeyError, match=r"binder_marker_yz"):
        write_frame(frame_buffers(leaves, 1), 0, frame)


def test_when_a_frame_value_has_the_wrong_shape_expect_an_error_not_a_silent_broadcast_mistake():
    leaves = observation_leaves(page_specs(np.array([[-2.0, 2.0]] * 3))["observation"])
    frame = random_page_frame(np.random.default_rng(0))
    frame[("state", "binder_marker_yz")] = np.zeros(6)  # flattened: numpy refuses [6] -> [3, 2]
    with pytest.raises(ValueError):
        assemble_observation(frame, leaves)


def test_state_keys_keep_the_sims_order_and_a_known_key_must_keep_its_shape():
    lim = np.array([[-2.0, 2.0]] * 3)
    spec = page_specs(lim, state_keys={"mocap_extra": (4,), "pinch_pos": (3,), "binder_marker_yz": (3, 2)})
    assert list(spec["observation"]["state"].keys()) == ["binder_marker_yz", "pinch_pos", "mocap_extra"]
    assert "state" not in page_specs(lim, state_keys={})["observation"].keys()
    with pytest.raises(ValueError, match=r"'binder_marker_yz' must have shape \[3, 2\]"):
        page_specs(lim, state_keys={"binder_marker_yz": (6,)})
    with pytest.raises(ValueError, match=r"'gripper_xy' must have shape \[2\]"):
        cable_specs(130, 0.02, state_keys={"gripper_xy": (3,)})


def test_cable_env_output_is_its_frame_through_the_shared_mechanism():
    env = CableEnv(world=CableWorldParams(episode_steps=2), seed=0)
    try:
        td = env.reset()
        leaves = observation_leaves(env.observation_spec)
        markers = td["tactile", "markers"].numpy().astype(np.float64)
        state = {k: td["state", k].numpy() for k in CABLE_STATE_KEYS}
        flags = {k: td["safety", k] for k in env.observation_spec["safety"].keys() if k != "applied_action"}
        frame = cable_frame(markers, td["safety", "applied_action"].numpy(), flags, float(td["time", "sim"]),
                            int(td["meta", "episode_seed"]), state)
        again = step_output(frame, leaves, reset=True, truncated=False)
        for key in leaves:
            assert torch.equal(again[key], td[key]), key
        assert torch.equal(td["observation"], td["tactile", "markers"].reshape(-1))
    finally:
        env.close()
