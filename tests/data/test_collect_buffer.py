"""Collector -> memmap buffer -> SliceSampler sequences."""

import torch

from tactrl.data import TRAJ_KEY, collect_episodes, sequence_buffer
from tactrl.envs import CableEnv, CableWorldParams
from tactrl.policies import RandomSectorPolicy


def test_collector_fills_buffer_with_whole_episodes_and_slices_stay_in_one(tmp_path):
    steps, episodes, slice_len = 60, 3, 20
    buf = sequence_buffer(tmp_path / "buffer", capacity=steps * episodes, slice_len=slice_len, batch_size=4 * slice_len)
    rows = []
    stats = collect_episodes(lambda: CableEnv(world=CableWorldParams(episode_steps=steps)), RandomSectorPolicy(seed=0),
                             episodes=episodes, episode_steps=steps, step_s=0.2, buffer=buf, progress=False, seed=0,
                             hooks=[lambda b: rows.append(b.shape)])
    assert stats.pairs == steps * episodes and stats.episodes == episodes
    assert rows == [torch.Size([1, steps])] * episodes
    assert len(buf) == steps * episodes
    assert (tmp_path / "buffer" / "storage" / "observation.memmap").exists()
    data = buf[:]
    ids = data[TRAJ_KEY]
    assert torch.unique(ids).numel() == episodes
    # each episode starts at t = 0.2 s (first step after reset) and runs contiguously
    times = data["next", "time", "sim"].reshape(episodes, steps)
    torch.testing.assert_close(times[:, 0], torch.full((episodes,), 0.2, dtype=torch.float64))
    torch.testing.assert_close(times.diff(dim=1), torch.full((episodes, steps - 1), 0.2, dtype=torch.float64))
    for _ in range(5):
        seq = buf.sample().reshape(-1, slice_len)
        assert torch.all(seq[TRAJ_KEY] == seq[TRAJ_KEY][:, :1])  # never crosses an episode boundary
        dt = seq["next", "time", "sim"].squeeze(-1).diff(dim=1)
        torch.testing.assert_close(dt, torch.full_like(dt, 0.2))  # consecutive steps


def test_saved_buffer_reopens_in_place_and_appends(tmp_path):
    from tensordict import TensorDict

    from tactrl.data import load_sequence_buffer, save_buffer

    def rows(start, n, traj):
        return TensorDict({"x": torch.arange(start, start + n, dtype=torch.float32)[:, None],
                           TRAJ_KEY: torch.full((n,), traj)}, [n])

    buf = sequence_buffer(tmp_path / "b", capacity=100, slice_len=5)
    buf.extend(rows(0, 20, 0))
    buf.extend(rows(20, 20, 1))
    save_buffer(buf, tmp_path / "b")
    again = load_sequence_buffer(tmp_path / "b", slice_len=5, length=20)  # drop the second trajectory
    assert len(again) == 20
    again.extend(rows(100, 20, 2))
    save_buffer(again, tmp_path / "b")
    final = load_sequence_buffer(tmp_path / "b", slice_len=5)
    x = final[:]["x"].squeeze(-1)
    torch.testing.assert_close(x, torch.cat([torch.arange(20.0), torch.arange(100.0, 120.0)]))
    seq = final.sample().reshape(-1, 5)
    assert torch.all(seq[TRAJ_KEY] == seq[TRAJ_KEY][:, :1])


def test_when_buffer_folder_is_not_a_saved_buffer_expect_error_naming_it(tmp_path):
    import pytest

    from tactrl.data import load_sequence_buffer

    with pytest.raises(FileNotFoundError, match="storage_metadata.json"):
        load_sequence_buffer(tmp_path)


def test_when_torchrl_changes_the_checkpoint_fields_cut_saved_buffer_edits_expect_failure(tmp_path):
    """``cut_saved_buffer`` shortens a saved buffer by editing torchrl's checkpoint (torchrl 0.15 has no public
    truncate): ``storage/storage_metadata.json`` ``len``, ``writer/metadata.json`` ``cursor`` and
    ``write_count``, read back by ``ReplayBuffer.loads``. A torchrl release that renames these files or fields,
    or stops reading them, fails here, naming what moved."""
    import json

    from tensordict import TensorDict

    from tactrl.data import load_sequence_buffer, save_buffer
    from tactrl.data._buffers import cut_saved_buffer

    def rows(start, n, traj):
        return TensorDict({"x": torch.arange(start, start + n, dtype=torch.float32)[:, None],
                           TRAJ_KEY: torch.full((n,), traj)}, [n])

    path = tmp_path / "b"
    buf = sequence_buffer(path, capacity=50, slice_len=5)
    buf.extend(rows(0, 30, 0))
    save_buffer(buf, path)
    storage, writer = path / "storage" / "storage_metadata.json", path / "writer" / "metadata.json"
    assert storage.is_file() and writer.is_file(), f"torchrl's checkpoint files moved: {sorted(map(str, path.rglob('*')))}"
    assert json.loads(storage.read_text()).get("len") == 30, f"no 'len' in {storage}: {storage.read_text()}"
    w = json.loads(writer.read_text())
    assert (w.get("cursor"), w.get("write_count")) == (30, 30), f"no 'cursor'/'write_count' in {writer}: {w}"
    cut_saved_buffer(path, 12)
    again = load_sequence_buffer(path, slice_len=5)  # ReplayBuffer.loads reads the fields back ...
    assert len(again) == 12 and again.write_count == 12, "ReplayBuffer.loads ignores the length fields"
    again.extend(rows(100, 5, 1))  # ... and the writer appends at the cut
    torch.testing.assert_close(again[:]["x"].squeeze(-1), torch.cat([torch.arange(12.0), torch.arange(100.0, 105.0)]))


def test_when_a_collection_resumes_expect_trajectory_ids_numbered_on_through_the_collector_state_dict():
    from tactrl.data._collect import CollectStats

    def ids(episodes, done=None, n_envs=1):
        from torchrl.envs import SerialEnv

        seen = []
        one = lambda: CableEnv(world=CableWorldParams(episode_steps=5))  # noqa: E731
        collect_episodes((lambda: SerialEnv(n_envs, one)) if n_envs > 1 else one, RandomSectorPolicy(seed=0),
                         episodes=episodes, episode_steps=5, step_s=0.2, progress=False, seed=0, done=done,
                         hooks=[lambda b: seen.append(b[TRAJ_KEY][:, 0].tolist())])
        return seen

    assert ids(3) == [[0], [1], [2]]
    assert ids(3, done=CollectStats(pairs=10, episodes=2)) == [[2]]  # as the uninterrupted run's third episode
    assert ids(6, done=CollectStats(pairs=20, episodes=4), n_envs=2) == [[4, 5]]
