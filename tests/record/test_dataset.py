"""McapDataset: recordings -> memmap TorchRL buffer whose SliceSampler yields whole-episode windows."""

from __future__ import annotations

import warnings

import pytest
import torch
from tensordict import MemoryMappedTensor, TensorDict

from tactrl.data import TRAJ_KEY as DATA_TRAJ_KEY
from tactrl.record import McapDataset, Recorder, RecordingError, RecordingLossWarning, iter_episodes
from tactrl.record._dataset import MARKER

FILE_KEY, EPISODE_KEY, RECORDED_TRAJ_KEY, TRAJ_KEY = (McapDataset.FILE_KEY, McapDataset.EPISODE_KEY,
                                                   McapDataset.RECORDED_TRAJ_KEY, McapDataset.TRAJ_KEY)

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
    from tactrl.record._reader import check_summary

    raw = (runs / "run1.mcap").read_bytes()
    last = check_summary(runs / "run1.mcap")[0].chunk_indexes[-3]
    (runs / "run1.mcap").write_bytes(raw[: last.chunk_start_offset + 50])  # killed while writing the last chunk
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ds = McapDataset(runs, slice_len=5, root=tmp_path / "ds")
    lost = [str(w.message) for w in caught if issubclass(w.category, RecordingLossWarning)]
    assert any("run1.mcap" in m and "not finished" in m for m in lost) and any("no end marker" in m for m in lost)
    assert 3 * 25 < len(ds) < 3 * 25 + 80
    assert any(not e["complete"] for e in ds.episodes)


def test_a_root_holding_the_recordings_is_never_deleted(folder):
    runs, _ = folder
    before = sorted(p.name for p in runs.iterdir())
    with pytest.raises(RecordingError, match="refusing to delete it") as ei:
        McapDataset(runs, root=runs)
    assert str(runs) in str(ei.value)
    with pytest.raises(RecordingError, match="refusing to delete it"):
        McapDataset(runs / "run0.mcap", root=runs.parent, rebuild=True)  # an ancestor of the input
    assert sorted(p.name for p in runs.iterdir()) == before
    assert [e.length for e in iter_episodes(runs / "run0.mcap")] == [25, 25, 25]


def test_a_root_that_is_not_a_tactrl_dataset_is_never_deleted(folder, tmp_path):
    runs, _ = folder
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("precious")
    with pytest.raises(RecordingError, match="not a tactrl dataset folder; refusing to delete it") as ei:
        McapDataset(runs, root=mine)
    assert str(mine) in str(ei.value)
    assert (mine / "notes.txt").read_text() == "precious" and [p.name for p in mine.iterdir()] == ["notes.txt"]
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no build left behind
    empty = tmp_path / "empty"
    empty.mkdir()
    assert len(McapDataset(runs, root=empty)) == 3 * 25 + 2 * 40  # an empty folder is fine


def test_rebuilding_a_dataset_root_replaces_it_whole(folder, tmp_path):
    runs, _ = folder
    root = tmp_path / "ds"
    first = McapDataset(runs, slice_len=5, root=root)
    assert (root / MARKER).is_file() and (root / "episodes.json").is_file()
    (root / "stale").write_text("from the old build")
    again = McapDataset(runs / "run1.mcap", slice_len=5, root=root)  # other inputs: a new fingerprint
    assert len(again) == 2 * 40 and len(again.episodes) == 2 and not (root / "stale").exists()
    assert again.sample().batch_size[0] == 20
    (root / MARKER).unlink()  # the meta file alone also marks it as ours
    forced = McapDataset(runs, slice_len=5, root=root, rebuild=True)
    assert len(forced) == len(first) and (root / MARKER).is_file()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no temp/old folders left
    reused = McapDataset(runs, slice_len=5, root=root)  # the renamed memmap loads from its final place
    assert _bits(reused[:]["observation"]).equal(_bits(first[:]["observation"]))


def test_a_crash_mid_build_leaves_no_dataset_that_looks_valid(folder, tmp_path, monkeypatch):
    runs, _ = folder
    root = tmp_path / "ds"

    def crash(self, *a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(TensorDict, "memmap_like", crash)
    with pytest.raises(KeyboardInterrupt):
        McapDataset(runs, root=root)
    assert not root.exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
