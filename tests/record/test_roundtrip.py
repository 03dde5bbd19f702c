"""Recorder -> MCAP -> iter_episodes: bit-exact values and timestamps, formats, multi-rate, batch shapes."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader

from tactrl.record import Recorder, RecordingError, inspect_recording, iter_episodes, read_meta
from tactrl.record._schema import EPISODE_TOPIC, Episode

from .conftest import assert_bit_exact, make_episodes, raw_messages


def _episodes(path):
    return [e for e in iter_episodes(path)]


def test_every_key_round_trips_bit_exact_from_a_collector_batch(tmp_path):
    data = make_episodes(3, 17, seed=1)
    with Recorder(tmp_path / "r.mcap") as rec:
        rec.write(data)
    eps = _episodes(tmp_path / "r.mcap")
    assert [e.episode for e in eps] == [0, 1, 2]
    for e, row in zip(eps, data):
        assert e.complete and e.reason == "done" and e.length == 17 and e.mode == "transitions"
        assert_bit_exact(e.td, row)
    # states are stored once per instant (T + 1 messages), root-only and next-only once per transition
    info = {c["topic"]: c for c in inspect_recording(tmp_path / "r.mcap")["channels"]}
    assert info["/observation"]["messages"] == 3 * 18 and info["/observation"]["role"] == "state"
    assert info["/action"]["messages"] == 3 * 17 and info["/next/reward"]["messages"] == 3 * 17


def test_log_times_follow_the_time_key_on_an_episode_timeline(tmp_path):
    data = make_episodes(2, 9, dt=0.01)
    with Recorder(tmp_path / "r.mcap") as rec:
        rec.write(data)
    msgs = raw_messages(tmp_path / "r.mcap")
    begins = {}
    with open(tmp_path / "r.mcap", "rb") as f:
        for _, ch, m in make_reader(f).iter_messages(topics=[EPISODE_TOPIC], log_time_order=False):
            ev = Episode.FromString(m.data)
            if ev.event == "begin":
                begins[ev.episode] = ev.base_ns
    # episode 0 starts 1 s into the timeline; episode 1 starts 1 s after episode 0's last message
    assert begins[0] == 1_000_000_000
    assert begins[1] == begins[0] + round(9 * 0.01 * 1e9) + 1_000_000_000
    t = np.round(np.arange(10) * 0.01 * 1e9).astype(np.int64)
    for topic, log_time, f in msgs:
        if topic == "/time/sim":
            ep, step = f.get(1, 0), f.get(2, 0)
            assert log_time == begins[ep] + t[step]
            value = np.frombuffer(f[5], dtype="<f8")[0]
            assert value == data[ep]["time", "sim"][min(step, 8), 0].item() or step == 9


def test_single_steps_and_split_sequences_give_the_same_episodes_as_one_batch(tmp_path):
    data = make_episodes(2, 12, seed=2)
    with Recorder(tmp_path / "steps.mcap") as rec:
        for t in range(12):
            rec.write(data[0, t])  # batch [] (a manual env loop)
        rec.write(data[1, :5])  # [T] pieces that chain
        rec.write(data[1, 5:])
    eps = _episodes(tmp_path / "steps.mcap")
    assert len(eps) == 2
    for e, row in zip(eps, data):
        assert e.complete
        assert_bit_exact(e.td, row)


def test_a_reset_inside_a_row_splits_it_into_episodes(tmp_path):
    a, b = make_episodes(1, 6, seed=3)[0], make_episodes(1, 4, seed=4)[0]
    a.set(("next", "done"), torch.zeros(6, 1, dtype=torch.bool))  # no done flag: the state chain must break
    b.set(("collector", "traj_ids"), a.get(("collector", "traj_ids"))[:4])
    row = torch.cat([a, b])
    with Recorder(tmp_path / "r.mcap") as rec:
        rec.write(row)
    eps = _episodes(tmp_path / "r.mcap")
    assert [e.length for e in eps] == [6, 4] and eps[0].reason == "break" and eps[1].reason == "done"
    assert_bit_exact(eps[0].td, a)
    assert_bit_exact(eps[1].td, b)


def test_instants_without_next_round_trip_and_end_on_close(tmp_path):
    data = make_episodes(1, 8)[0].exclude("next", "action", "collector")
    with Recorder(tmp_path / "r.mcap") as rec:
        for t in range(8):
            rec.write(data[t])
    (e,) = _episodes(tmp_path / "r.mcap")
    assert e.mode == "instants" and e.length == 8 and e.reason == "closed"
    assert_bit_exact(e.td, data)


@pytest.mark.parametrize("chunked,compression,crc", list(itertools.product([True, False], ["zstd", "lz4", "none"],
                                                                          [True, False])))
def test_format_matrix_round_trips(tmp_path, chunked, compression, crc):
    data = make_episodes(2, 7, seed=5)
    path = tmp_path / "r.mcap"
    with Recorder(path, chunked=chunked, compression=compression, crc=crc, chunk_size=4096) as rec:
        rec.write(data)
    for e, row in zip(_episodes(path), data):
        assert_bit_exact(e.td, row)
    info = inspect_recording(path)
    assert info["status"] == "complete" and info["chunks"] == (info["chunks"] if chunked else 0)
    assert (info["chunks"] > 1) == chunked
    with open(path, "rb") as f:  # mcap's own reader, CRCs checked where written
        assert sum(1 for _ in make_reader(f, validate_crcs=True).iter_messages()) == info["messages"]


def test_multirate_channel_keeps_its_own_sample_timestamps(tmp_path):
    data = make_episodes(1, 5, dt=0.01, multirate_pac=True)
    with Recorder(tmp_path / "r.mcap", multirate={"tactile/pac": (-1, 2200.0)}) as rec:
        rec.write(data)
    (e,) = _episodes(tmp_path / "r.mcap")
    assert_bit_exact(e.td, data[0])
    pac = [(lt, f) for topic, lt, f in raw_messages(tmp_path / "r.mcap") if topic == "/tactile/pac"]
    assert len(pac) == 6 * 22  # 6 instants x 22 samples, each its own message
    step_ns = {f.get(2, 0): lt for topic, lt, f in raw_messages(tmp_path / "r.mcap") if topic == "/time/sim"}
    states = torch.cat([data[0]["tactile", "pac"], data[0]["next", "tactile", "pac"][-1:]])  # [6, 2, 22]
    for lt, f in pac:
        step, sample = f.get(2, 0), f.get(3, 0)
        # sample j of 22 sits (j - 21) / 2200 s before the step's time (the last one at the step)
        assert lt == step_ns[step] + round((sample - 21) / 2200 * 1e9)
        np.testing.assert_array_equal(np.frombuffer(f[5], "<f4"), states[step, :, sample].numpy())
    times = sorted(lt for lt, _ in pac)
    assert np.allclose(np.diff(times[:22]), 1e9 / 2200, atol=1)
    rows = {c["topic"]: c for c in inspect_recording(tmp_path / "r.mcap")["channels"]}
    assert rows["/tactile/pac"]["rate_hz"] == pytest.approx(2200, rel=0.06)  # gaps between steps included
    assert rows["/observation"]["rate_hz"] == pytest.approx(100)


def test_standard_protobuf_decodes_every_message_to_the_same_values(tmp_path):
    data = make_episodes(1, 4, seed=6)
    with Recorder(tmp_path / "r.mcap") as rec:
        rec.write(data)
    with open(tmp_path / "r.mcap", "rb") as f:
        n = 0
        for schema, ch, m in make_reader(f).iter_messages():
            assert schema.encoding == "protobuf" and ch.message_encoding == "protobuf"
            pool = descriptor_pool.DescriptorPool()
            for fd in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
                pool.Add(fd)
            msg = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name)).FromString(m.data)
            if ch.topic == "/observation":
                want = torch.cat([data[0]["observation"], data[0]["next", "observation"][-1:]])[msg.step]
                np.testing.assert_array_equal(np.array(msg.data, dtype=np.float32), want.numpy())
                assert list(msg.shape) == [6]
            if ch.topic == "/safety/slipped":
                want = torch.cat([data[0]["safety", "slipped"], data[0]["next", "safety", "slipped"][-1:]])[msg.step]
                assert list(msg.data) == want.tolist()
            n += 1
    assert n > 0


def test_metadata_and_attachments_explain_the_recording(tmp_path):
    (tmp_path / "notes.txt").write_text("cable 0.3 m")
    cfg = {"seed": 3, "env": {"world": {"episode_steps": 7}}}
    with Recorder(tmp_path / "r.mcap", config=cfg, params={"gelsight": {"rows": 10}},
                  attachments=[("mjcf/part.xml", b"<mujoco/>", "application/xml"), tmp_path / "notes.txt"]) as rec:
        rec.write(make_episodes(1, 3))
    meta = read_meta(tmp_path / "r.mcap")
    assert meta.config == cfg and meta.complete
    assert meta.info["tactrl_version"] and len(meta.info["git_revision"]) in (40, 7) or meta.info["git_revision"] == "unknown"
    assert set(meta.attachments) == {"params.json", "mjcf/part.xml", "notes.txt"}
    assert meta.attachments["mjcf/part.xml"] == b"<mujoco/>" and meta.attachments["notes.txt"] == b"cable 0.3 m"
    assert meta.episodes[0]["steps"] == "3" and meta.episodes[0]["reason"] == "done"


def test_a_model_path_scene_is_attached_with_every_file_it_includes(tmp_path):
    model = tmp_path / "m" / "scene.xml"
    model.parent.mkdir()
    model.write_text('<mujoco><include file="part.xml"/></mujoco>')
    (model.parent / "part.xml").write_text("<mujoco/>")
    with Recorder(tmp_path / "r.mcap", params={"gelsight": {"rows": 10}}, model_path=model) as rec:
        rec.write(make_episodes(1, 3))
    meta = read_meta(tmp_path / "r.mcap")
    assert set(meta.attachments) == {"params.json", "mjcf/scene.xml", "mjcf/part.xml"}
    assert meta.attachments["mjcf/part.xml"] == b"<mujoco/>"
    with pytest.raises(RecordingError, match="model_path .*absent.xml is not a file"):
        Recorder(tmp_path / "r2.mcap", model_path=tmp_path / "absent.xml")
    assert not (tmp_path / "r2.mcap").exists()


def test_topic_and_time_filters(tmp_path):
    data = make_episodes(2, 10, dt=0.1)
    with Recorder(tmp_path / "r.mcap", chunk_size=1024) as rec:
        rec.write(data)
    (e0, e1) = _episodes(tmp_path / "r.mcap")
    only = list(iter_episodes(tmp_path / "r.mcap", topics=["/observation", "action", ("next", "reward")]))
    assert set(only[0].td.keys(True, True)) == {"observation", ("next", "observation"), "action", ("next", "reward")}
    assert_bit_exact(only[1].td, e1.td.select("observation", ("next", "observation"), "action", ("next", "reward")))
    # episode 1 spans log time 3.0 .. 4.0 s; keep 3.25 <= t < 3.75: root instants 3.3 .. 3.6 s
    (piece,) = list(iter_episodes(tmp_path / "r.mcap", start_s=3.25, end_s=3.75))
    assert piece.episode == 1
    t = piece.td["time", "sim"].reshape(-1)
    assert torch.allclose(t, torch.tensor([0.3, 0.4, 0.5, 0.6], dtype=torch.float64))
    assert_bit_exact(piece.td, e1.td[3:7])


def test_excluded_and_non_tensor_keys_are_not_recorded(tmp_path):
    data = make_episodes(1, 3)
    with Recorder(tmp_path / "r.mcap", exclude=["pixels", "state/half"]) as rec:
        rec.write(data)
    (e,) = _episodes(tmp_path / "r.mcap")
    assert_bit_exact(e.td, data[0].exclude("pixels", ("next", "pixels"), ("state", "half"), ("next", "state", "half")))


def test_keys_with_a_zero_size_dimension_round_trip(tmp_path):
    data = make_episodes(1, 5, seed=8)[0]
    for where in ((), ("next",)):  # a state key, empty per step
        data.set((*where, "contacts"), torch.zeros(5, 0, 3))
    data.set("no_command", torch.zeros(5, 0, dtype=torch.int64))  # a root-only key
    with Recorder(tmp_path / "r.mcap") as rec:
        rec.write(data)
    (e,) = _episodes(tmp_path / "r.mcap")
    assert e.complete and e.td["contacts"].shape == (5, 0, 3) and e.td["no_command"].dtype == torch.int64
    assert_bit_exact(e.td, data)


@pytest.mark.parametrize("batch", [[2, 0], [2, 3, 0], [0], [0, 3], [2, 0, 3]])
def test_a_write_with_no_steps_is_a_no_op(tmp_path, batch):
    from tensordict import TensorDict

    with Recorder(tmp_path / "r.mcap") as rec:
        rec.write(TensorDict({"x": torch.zeros(*batch, 2)}, batch))
        rec.write(TensorDict({"x": torch.ones(3, 2)}, [3]))
    (ep,) = iter_episodes(tmp_path / "r.mcap")
    assert torch.equal(ep.td["x"], torch.ones(3, 2))
