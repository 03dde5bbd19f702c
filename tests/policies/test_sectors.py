"""The §3.4.2 velocity-command protocol."""

import math

import pytest
import torch
from tensordict import TensorDict

from tactrl.policies import RandomSectorPolicy, SectorCommand


def commands(policy: SectorCommand, times: torch.Tensor) -> torch.Tensor:
    return torch.stack([policy(t.reshape(-1, 1)) for t in times])  # [T, N, 2]


def test_speed_resolution_and_one_sector_per_segment_each_cycle():
    policy = SectorCommand(speed_m_per_s=0.03, sectors=6, resolution_deg=5.0, segment_s=2.0, seed=0)
    n = 8
    times = torch.arange(0, 24.0, 0.2)[:, None].expand(-1, n)  # two cycles of six 2 s segments
    v = commands(policy, times)
    torch.testing.assert_close(v.norm(dim=-1), torch.full(v.shape[:2], 0.03))
    deg = torch.rad2deg(torch.atan2(v[..., 1], v[..., 0])) % 360
    on_grid = torch.remainder(deg + 1e-3, 5.0)
    assert torch.all(on_grid < 2e-3)  # 5 degree resolution
    per_segment = deg.reshape(12, 10, n)
    assert torch.all(per_segment.max(dim=1).values - per_segment.min(dim=1).values < 1e-3)  # constant in a segment
    sector = (per_segment[:, 0] // 60).long()  # [12, n]
    for cycle in (sector[:6], sector[6:]):
        assert torch.all(torch.sort(cycle, dim=0).values == torch.arange(6)[:, None])  # every sector once


def test_fresh_episode_draws_new_directions_per_env():
    policy = SectorCommand(seed=1)
    t = torch.tensor([[0.0], [0.0]])
    first = policy(t)
    assert not torch.allclose(first[0], first[1])
    later = policy(torch.tensor([[0.4], [0.4]]))
    torch.testing.assert_close(later, first)  # same segment, same episode
    again = policy(torch.tensor([[0.0], [0.4]]))  # env 0 restarts, env 1 goes on
    torch.testing.assert_close(again[1], first[1])


def test_same_seed_same_commands():
    t = torch.arange(0, 30, 0.2)[:, None, None]
    a = commands(SectorCommand(seed=3), t)
    b = commands(SectorCommand(seed=3), t)
    c = commands(SectorCommand(seed=4), t)
    assert torch.equal(a, b) and not torch.equal(a, c)


def test_policy_module_reads_time_and_episode_seed_and_writes_action():
    td = TensorDict({"time": {"sim": torch.zeros(3, 1, dtype=torch.float64)},
                     "meta": {"episode_seed": torch.tensor([[7], [8], [7]])}}, batch_size=[3])
    out = RandomSectorPolicy(seed=0)(td)
    assert out["action"].shape == (3, 2) and out["action"].dtype == torch.float32
    torch.testing.assert_close(out["action"][0], out["action"][2])  # same episode seed, same commands
    assert not torch.allclose(out["action"][0], out["action"][1])
    again = RandomSectorPolicy(seed=0)(td.clone())
    torch.testing.assert_close(again["action"], out["action"])  # independent of the policy's history


@pytest.mark.parametrize("kw", [{"speed_m_per_s": 0}, {"sectors": 0}, {"resolution_deg": 61}, {"segment_s": -1}])
def test_when_protocol_invalid_expect_error_naming_field(kw):
    with pytest.raises(ValueError, match=next(iter(kw))):
        SectorCommand(**kw)


def test_sector_geometry_matches_the_paper():
    policy = SectorCommand()
    assert policy.width_deg == 60 and policy.choices == 12 and math.isclose(policy.speed, 0.03)
