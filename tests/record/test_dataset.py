"""McapDataset: recordings -> memmap TorchRL buffer whose SliceSampler yields whole-episode windows."""

from __future__ import annotations

import warnings

import pytest
import torch
from tensordict import MemoryMappedTensor

from tactrl.data import TRAJ_KEY as DATA_TRAJ_KEY
from tactrl.record import EPISODE_KEY, FILE_KEY, RECORDED_TRAJ_KEY, TRAJ_KEY, McapDataset, Recorder, RecordingLossWarning

from .conftest import assert_bit_exact, make_episodes


def _bits(t: torch.Tensor) -> torch.Tensor:
    return t.contiguous().view(torch.uint8)


@pytest.fixture
def folder(tmp_path):
    runs = tmp_path / "recordings"
    data = [make_episodes(3, 25, seed=1), make_episodes(2, 40, seed=2)]
    for i, d in enumerate(data):
        with Recorder(runs / f"run{i}.mcap", chunk_size=2048) as rec:
            rec.write(d)
    return runs, data


def test_folder_becomes_a_memmap_buffer_of_episodes_with_next_and_traj_ids(folder, tmp_path):
    runs, data = folder
    ds = McapDataset(runs, slice_len=10, root=tmp_path / "ds")
    assert TRAJ_KEY == DATA_TRAJ_KEY
    assert len(ds) == 3 * 25 + 2 * 40 and len(ds.episodes) == 5
    stored = ds[:]
    assert isinstance(ds.storage._storage.get("observation"), MemoryMappedTensor)
    assert ("next", "observation") in stored.keys(True)
    for i, ep in enumerate(ds.episodes):
        sl = stored[ep["start"]:ep["start"] + ep["length"]]
        assert (sl[TRAJ_KEY] == i).all() and (sl[FILE_KEY] == (0 if i < 3 else 1)).all()
        want = data[0 if i < 3 else 1][ep["episode"]]
        assert_bit_exact(sl.exclude(TRAJ_KEY, FILE_KEY, EPISODE_KEY, RECORDED_TRAJ_KEY),
                         want.exclude(("collector", "traj_ids")))
        assert (sl[RECORDED_TRAJ_KEY] == want["collector", "traj_ids"]).all()


def test_slice_sampler_yields_whole_episode_windows(folder, tmp_path):
    runs, _ = folder
    ds = McapDataset(runs, batch_size=40 * 10, slice_len=40, root=tmp_path / "ds")
    for _ in range(3):
        seq = ds.sample().reshape(-1, 40)
        assert (seq[TRAJ_KEY] == seq[TRAJ_KEY][:, :1]).all()  # one episode per window
        t = seq["time", "sim"][..., 0]
        assert torch.allclose(t[:, 1:] - t[:, :-1], torch.full_like(t[:, 1:], 0.2))  # consecutive steps
        assert _bits(seq["next", "observation"][:, :-1]).equal(_bits(seq["observation"][:, 1:]))
    # only the 40-step episodes are long enough for a strict 40-step window
    assert set(ds.sample()[FILE_KEY].tolist()) == {1}


def test_the_memmap_is_reused_while_the_recordings_are_unchanged(folder, tmp_path, monkeypatch):
    runs, _ = folder
    first = McapDataset(runs, slice_len=5, root=tmp_path / "ds")
    monkeypatch.setattr(McapDataset, "_build", lambda self: pytest.fail("rebuilt an unchanged dataset"))
    again = McapDataset(runs, slice_len=5, root=tmp_path / "ds")
    assert len(again) == len(first) and again.episodes == first.episodes
    assert _bits(again[:]["observation"]).equal(_bits(first[:]["observation"]))  # NaNs included


def test_topic_and_time_filters_reach_the_dataset(folder, tmp_path):
    runs, data = folder
    ds = McapDataset(runs / "run0.mcap", topics=["/observation", "/action"], start_s=1.0, end_s=3.0,
                     root=tmp_path / "ds")
    keys = set(ds[:].exclude(TRAJ_KEY, FILE_KEY, EPISODE_KEY).keys(True, True))
    assert keys == {"observation", ("next", "observation"), "action"}
    # episode 0 spans log time 1.0 .. 6.0 s; [1.0, 3.0) holds its instants t = 0.0 .. 1.8 s: 10 instants, 9 transitions
    assert len(ds.episodes) == 1 and len(ds) == 9


def test_a_damaged_recording_gives_its_intact_part_and_a_warning(folder, tmp_path):
    runs, data = folder
    from tactrl.record._reader import _summary

    raw = (runs / "run1.mcap").read_bytes()
    last = _summary(runs / "run1.mcap").chunk_indexes[-3]
    (runs / "run1.mcap").write_bytes(raw[: last.chunk_start_offset + 50])  # killed while writing the last chunk
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ds = McapDataset(runs, slice_len=5, root=tmp_path / "ds")
    lost = [str(w.message) for w in caught if issubclass(w.category, RecordingLossWarning)]
    assert any("run1.mcap" in m and "not finished" in m for m in lost) and any("no end marker" in m for m in lost)
    assert 3 * 25 < len(ds) < 3 * 25 + 80
    assert any(not e["complete"] for e in ds.episodes)
