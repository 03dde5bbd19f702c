"""Synthetic transition streams for the recorder tests: every recordable dtype, chained states."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from mcap.reader import make_reader
from tensordict import TensorDict, TensorDictBase

from tactrl.record._schema import TensorView

STATE_LEAVES = {  # key -> (per-step shape, dtype)
    ("observation",): ((6,), torch.float32),
    ("tactile", "markers"): ((5, 2), torch.float32),
    ("state", "tension"): ((1,), torch.float64),
    ("state", "half"): ((3,), torch.float16),
    ("state", "brain"): ((2,), torch.bfloat16),
    ("state", "count"): ((1,), torch.int64),
    ("state", "small"): ((2,), torch.int16),
    ("state", "tiny"): ((2,), torch.int8),
    ("state", "u32"): ((2,), torch.int32),
    ("pixels",): ((2, 3, 3), torch.uint8),
    ("safety", "slipped"): ((1,), torch.bool),
}


def _rand(g: torch.Generator, shape, dtype) -> torch.Tensor:
    if dtype == torch.bool:
        return torch.rand(shape, generator=g) > 0.5
    if dtype == torch.uint8:
        return torch.randint(0, 256, shape, generator=g, dtype=torch.uint8)
    if not dtype.is_floating_point:
        info = torch.iinfo(dtype)
        return torch.randint(max(info.min, -2**40), min(info.max, 2**40), shape, generator=g, dtype=torch.int64).to(dtype)
    x = torch.randn(shape, generator=g, dtype=torch.float64) * 100
    x.view(-1)[0] = float("nan") if x.numel() > 1 else x.view(-1)[0]  # NaN must survive bit-exactly
    return x.to(dtype)


def make_episodes(n: int, steps: int, seed: int = 0, dt: float = 0.2, extra: dict | None = None,
                  multirate_pac: bool = False) -> TensorDict:
    """``[n, steps]`` transitions: chained states (next[t] == root[t+1]), done at the last step,
    ``("time","sim")`` from 0, ``action`` root-only, ``reward`` next-only, collector traj ids."""
    g = torch.Generator().manual_seed(seed)
    leaves = dict(STATE_LEAVES)
    if multirate_pac:
        leaves[("tactile", "pac")] = ((2, 22), torch.float32)
    leaves.update(extra or {})
    td = TensorDict({}, batch_size=[n, steps])
    for key, (shape, dtype) in leaves.items():
        s = _rand(g, (n, steps + 1, *shape), dtype)
        td.set(key, s[:, :-1].clone())
        td.set(("next", *key), s[:, 1:].clone())
    t = (torch.arange(steps + 1, dtype=torch.float64) * dt).expand(n, steps + 1).unsqueeze(-1)
    td.set(("time", "sim"), t[:, :-1].clone())
    td.set(("next", "time", "sim"), t[:, 1:].clone())
    done = torch.zeros(n, steps + 1, 1, dtype=torch.bool)
    done[:, -1] = True
    td.set("done", done[:, :-1].clone())
    td.set(("next", "done"), done[:, 1:].clone())
    td.set("action", torch.randn(n, steps, 2, generator=g))
    td.set(("next", "reward"), torch.randn(n, steps, 1, generator=g))
    td.set(("collector", "traj_ids"), torch.arange(seed * 100, seed * 100 + n).unsqueeze(-1).expand(n, steps).clone())
    return td


def assert_bit_exact(got: TensorDictBase, want: TensorDictBase) -> None:
    """Same keys, shapes, dtypes and bits (NaN payloads included)."""
    gk = set(got.keys(include_nested=True, leaves_only=True))
    wk = set(want.keys(include_nested=True, leaves_only=True))
    assert gk == wk, f"keys differ: {gk ^ wk}"
    assert got.batch_size == want.batch_size
    for k in wk:
        a, b = got.get(k), want.get(k)
        assert a.dtype == b.dtype and a.shape == b.shape, (k, a.dtype, b.dtype, a.shape, b.shape)
        assert a.contiguous().view(torch.uint8).equal(b.contiguous().view(torch.uint8)), f"{k} differs"


def parse_fields(data: bytes) -> dict[int, object]:
    """A tensor message's fields by number (1 episode, 2 step, 3 sample, 5 data bytes), decoded by protobuf."""
    v = TensorView.FromString(data)
    return {1: v.episode, 2: v.step, 3: v.sample, 4: v.shape, 5: v.data}


def raw_messages(path) -> list[tuple[str, int, dict]]:
    """(topic, log_time, parsed protobuf fields) of every tensor message, with mcap's reader, in file order."""
    with open(path, "rb") as f:
        return [(ch.topic, m.log_time, parse_fields(m.data)) for _, ch, m in
                make_reader(f).iter_messages(log_time_order=False) if ch.topic != "/tactrl/episode"]


@pytest.fixture
def episodes():
    return make_episodes


def np_bits(t: torch.Tensor) -> np.ndarray:
    return t.contiguous().view(torch.uint8).numpy()
