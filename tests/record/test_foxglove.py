"""The foxglove-sdk writer: same recordings as mcap's writer made, MPC plan keys, the live WebSocket view,
a damaged summary section."""

from __future__ import annotations

import asyncio
import base64
import json
import socket
import struct
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader
from tensordict import TensorDict

from tactrl.record import Recorder, RecordingError, RecordingLossWarning, inspect_recording, iter_episodes, read_meta

from .conftest import assert_bit_exact, make_episodes

BEFORE = Path(__file__).with_name("data") / "before_mcap_writer.mcap"


def test_a_recording_made_by_mcaps_writer_and_one_made_by_foxglove_sdk_decode_to_the_same_tensordicts(tmp_path):
    # BEFORE was made by the mcap.writer.Writer Recorder (commit d6e9173) from exactly these writes
    data = make_episodes(2, 6, seed=11, multirate_pac=True)
    after = tmp_path / "after.mcap"
    with Recorder(after, chunk_size=1024, multirate={"tactile/pac": (-1, 2200.0)}, config={"seed": 11},
                  params={"p": 1}, metadata={"extra": {"a": "b"}}) as rec:
        rec.write(data)
        rec.write(data[0, :3].exclude("next", "action", "collector"))
    old, new = list(iter_episodes(BEFORE)), list(iter_episodes(after))
    assert len(old) == len(new) == 3
    for o, n, want in zip(old, new, [data[0], data[1], data[0, :3].exclude("next", "action", "collector")]):
        assert (o.episode, o.length, o.complete, o.reason, o.mode, o.traj_id) == \
               (n.episode, n.length, n.complete, n.reason, n.mode, n.traj_id)
        assert_bit_exact(o.td, n.td)
        assert_bit_exact(n.td, want)
    mo, mn = read_meta(BEFORE), read_meta(after)
    assert mo.config == mn.config and mo.attachments == mn.attachments and mo.episodes[0].keys() == mn.episodes[0].keys()
    assert mo.metadata["extra"] == mn.metadata["extra"]
    topics = lambda p: {c["topic"]: (c["schema"], c["role"], c["dtype"], c["shape"], c["messages"])  # noqa: E731
                        for c in inspect_recording(p)["channels"]}
    assert topics(BEFORE) == topics(after)
    with open(BEFORE, "rb") as fo, open(after, "rb") as fn:  # the same channel metadata, message for message
        so, sn = make_reader(fo).get_summary(), make_reader(fn).get_summary()
        assert sorted((c.topic, tuple(sorted(c.metadata.items()))) for c in so.channels.values()) == \
               sorted((c.topic, tuple(sorted(c.metadata.items()))) for c in sn.channels.values())
        assert "foxglove-sdk" in make_reader(fn).get_header().library


def test_mpc_plan_keys_record_and_read_back(tmp_path):
    n, T, N = 1, 4, 10
    g = torch.Generator().manual_seed(0)
    td = make_episodes(n, T, seed=3)
    plan = {"mean": torch.randn(n, T, N + 1, 2, generator=g), "cov": torch.randn(n, T, N + 1, 2, 2, generator=g),
            "status": torch.randint(0, 3, (n, T, 1), generator=g), "solve_ms": torch.rand(n, T, 1, generator=g)}
    td.set("plan", TensorDict(plan, [n, T]))
    with Recorder(tmp_path / "r.mcap") as rec:
        rec.write(td)
    (ep,) = list(iter_episodes(tmp_path / "r.mcap"))
    assert_bit_exact(ep.td, td[0])
    assert ep.roles[("plan", "cov")] == ("root", "/plan/cov") and ep.td["plan", "cov"].shape == (T, N + 1, 2, 2)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_live_view_serves_the_channels_to_a_foxglove_websocket_client(tmp_path):
    websockets = pytest.importorskip("websockets")
    data = make_episodes(1, 30, seed=2)

    async def watch(rec: Recorder) -> tuple[dict, bytes]:
        async with websockets.connect(rec.live_url, subprotocols=["foxglove.sdk.v1"]) as ws:
            ws_channels: dict[int, dict] = {}
            while "/tactile/markers" not in {c["topic"] for c in ws_channels.values()}:
                msg = json.loads(await asyncio.wait_for(ws.recv(), 20))
                if msg["op"] == "advertise":
                    ws_channels.update({c["id"]: c for c in msg["channels"]})
                elif len(ws_channels) == 0:
                    rec.write(data[:, :1])  # channels appear with their first message
            (cid,) = [i for i, c in ws_channels.items() if c["topic"] == "/tactile/markers"]
            await ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": cid}]}))
            for t in range(1, 30):
                rec.write(data[:, t:t + 1])
                await asyncio.sleep(0.01)
                try:
                    frame = await asyncio.wait_for(ws.recv(), 0.2)
                except asyncio.TimeoutError:
                    continue
                if isinstance(frame, bytes) and frame[0] == 1:  # MessageData: op, subscription id, log time, payload
                    sub, _ = struct.unpack_from("<IQ", frame, 1)
                    assert sub == 7
                    return ws_channels[cid], frame[13:]
            raise AssertionError("no message received")

    with Recorder(tmp_path / "r.mcap", live=True, live_port=_free_port()) as rec:
        channel, payload = asyncio.run(watch(rec))
    assert channel["encoding"] == "protobuf" and channel["schemaName"] == "tactrl.FloatTensor"
    pool = descriptor_pool.DescriptorPool()  # decode with the schema the server advertised, as the app does
    for fd in descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"])).file:
        pool.Add(fd)
    msg = message_factory.GetMessageClass(pool.FindMessageTypeByName("tactrl.FloatTensor")).FromString(payload)
    markers = torch.cat([data[0]["tactile", "markers"], data[0]["next", "tactile", "markers"][-1:]])
    assert list(msg.shape) == [5, 2]
    np.testing.assert_array_equal(np.array(msg.data, np.float32).reshape(5, 2), markers[msg.step].numpy())
    assert len(list(iter_episodes(tmp_path / "r.mcap"))) == 1  # and the file has it all


def test_when_the_live_port_is_taken_expect_recording_error_naming_the_port(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(RecordingError, match=f"port {port}"):
            Recorder(tmp_path / "r.mcap", live=True, live_port=port)


def test_when_the_summary_section_is_damaged_expect_the_data_section_read_and_the_damage_said(tmp_path):
    data = make_episodes(2, 8, seed=9)
    path = tmp_path / "r.mcap"
    with Recorder(path) as rec:
        rec.write(data)
    raw = bytearray(path.read_bytes())
    with open(path, "rb") as f:
        summary_start = make_reader(f).get_summary() and struct.unpack_from("<Q", raw, len(raw) - 37 + 9)[0]
    hit = raw.index(b"observation", summary_start)  # the summary's copy of the channel's key
    raw[hit] = ord("n")  # "nbservation"
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(raw))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        eps = list(iter_episodes(bad))
    assert any("summary section CRC mismatch" in str(w.message) for w in caught
               if issubclass(w.category, RecordingLossWarning))
    for e, row in zip(eps, data):
        assert_bit_exact(e.td, row)  # the data section's channels: the right key
    with pytest.raises(RecordingError, match="summary section CRC mismatch"):
        list(iter_episodes(bad, strict=True))
    info = inspect_recording(bad)
    assert info["status"] == "recoverable" and not info["summary_ok"]
    assert any("summary" in line for line in info["loss"])
