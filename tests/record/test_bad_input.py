"""Damaged or foreign recordings: a RecordingError naming file, channel and offset, or the intact data
plus a RecordingLossWarning saying what was lost; never a silent drop."""

from __future__ import annotations

import warnings

import pytest
import torch
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from tactrl.record import (
    CorruptChunkError, MissingChannelError, RecorderClosedError, Recorder, RecordingError, RecordingLossWarning,
    ShapeMismatchError, TruncatedRecordingError, UnknownSchemaError, McapDataset, inspect_recording, iter_episodes,
)
from tactrl.record._reader import check_summary
from tactrl.record._schema import TensorView, tensor_head

from .conftest import assert_bit_exact, make_episodes


@pytest.fixture
def recording(tmp_path):
    data = make_episodes(4, 30, seed=7)
    path = tmp_path / "r.mcap"
    with Recorder(path, chunk_size=2048, compression="none") as rec:
        rec.write(data)
    return path, data


def _read(path, **kw):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        eps = list(iter_episodes(path, **kw))
    return eps, [str(w.message) for w in caught if issubclass(w.category, RecordingLossWarning)]


def test_when_file_is_truncated_mid_chunk_expect_earlier_episodes_and_a_loss_warning(recording, tmp_path):
    path, data = recording
    raw = path.read_bytes()
    summary = check_summary(path)[0]
    cut_at = summary.chunk_indexes[len(summary.chunk_indexes) // 2].chunk_start_offset + 100
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(raw[:cut_at])
    eps, lost = _read(cut)
    assert eps, "the data before the cut is returned"
    for e in eps:
        if e.complete:
            assert_bit_exact(e.td, data[e.episode])
        else:  # the episode the cut went through: an exact prefix
            assert_bit_exact(e.td, data[e.episode, :e.length])
    assert any(str(cut) in m and "not finished" in m and str(len(raw[:cut_at])) in m for m in lost), lost
    assert any("no end marker" in m for m in lost)
    with pytest.raises(TruncatedRecordingError) as err:
        list(iter_episodes(cut, strict=True))
    assert err.value.path == cut and err.value.offset is not None and err.value.offset < cut_at


def test_when_file_ends_before_the_header_expect_truncated_recording_error(recording, tmp_path):
    stub = tmp_path / "stub.mcap"
    stub.write_bytes(recording[0].read_bytes()[:5])
    with pytest.raises(TruncatedRecordingError) as err:
        list(iter_episodes(stub))
    assert err.value.path == stub and "before the MCAP header" in str(err.value)


def test_when_file_is_not_mcap_expect_recording_error_naming_it(tmp_path):
    bad = tmp_path / "notes.mcap"
    bad.write_text("definitely not an mcap file")
    with pytest.raises(RecordingError, match="not an MCAP file") as err:
        list(iter_episodes(bad))
    assert err.value.offset == 0


def test_when_a_chunk_has_a_bad_crc_expect_it_skipped_with_a_warning_and_the_rest_read(recording, tmp_path):
    path, data = recording
    summary = check_summary(path)[0]
    victim = summary.chunk_indexes[3]
    raw = bytearray(path.read_bytes())
    raw[victim.chunk_start_offset + victim.chunk_length - 50] ^= 0xFF  # a byte inside its (uncompressed) data
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(raw))
    eps, lost = _read(bad)
    assert any(f"chunk at byte {victim.chunk_start_offset}" in m and "crc" in m.lower() for m in lost), lost
    hit = {e.episode for e in eps if not e.complete}
    assert hit, "the episode with the bad chunk is reported incomplete"
    assert any("lost" in m and "episode" in m for m in lost)
    for e in eps:  # every piece returned is intact data of its episode
        ref = data[e.episode]
        start = int(round(float(e.td["time", "sim"][0, 0]) / 0.2))
        assert_bit_exact(e.td, ref[start:start + e.length])
    assert {e.episode for e in eps if e.complete} >= set(range(4)) - hit  # later chunks still read
    with pytest.raises(CorruptChunkError) as err:
        list(iter_episodes(bad, strict=True))
    assert err.value.offset == victim.chunk_start_offset and err.value.path == bad


def _copy_with(path, out, extra):
    """Rewrite ``path`` with mcap's writer, calling ``extra(writer, channel_ids)`` before the messages."""
    with open(path, "rb") as f:
        r = make_reader(f)
        s = r.get_summary()
        msgs = list(r.iter_messages(log_time_order=False))
    with open(out, "wb") as fh:
        w = Writer(fh, compression=CompressionType.NONE)
        w.start()
        sid = {k: w.register_schema(v.name, v.encoding, v.data) for k, v in s.schemas.items()}
        cid = {k: w.register_channel(v.topic, v.message_encoding, sid[v.schema_id], v.metadata)
               for k, v in s.channels.items()}
        hook = extra(w, cid)
        for _, ch, m in msgs:
            data = hook(ch, m) if hook else m.data
            w.add_message(cid[ch.id], m.log_time, data, m.log_time)
        w.finish()


def test_when_a_channel_has_an_unknown_schema_expect_a_warning_or_an_error_if_asked_for(recording, tmp_path):
    path, data = recording
    out = tmp_path / "foreign.mcap"

    def add_foreign(w, cid):
        sch = w.register_schema("acme.Thing", "jsonschema", b'{"type": "object"}')
        ch = w.register_channel("/acme/thing", "json", sch)
        w.add_message(ch, 1, b'{"x": 1}', 1)

    _copy_with(path, out, add_foreign)
    eps, lost = _read(out)
    assert len(eps) == 4 and all(e.complete for e in eps)  # the tactrl channels are all there
    assert any("/acme/thing" in m and "acme.Thing" in m for m in lost), lost  # ... and the skip is said
    with pytest.raises(UnknownSchemaError) as err:
        list(iter_episodes(out, topics=["/acme/thing"]))
    assert err.value.channel == "/acme/thing" and err.value.path == out
    with pytest.raises(UnknownSchemaError):
        list(iter_episodes(out, strict=True))


def test_when_a_requested_channel_is_missing_expect_missing_channel_error(recording):
    path, _ = recording
    with pytest.raises(MissingChannelError) as err:
        list(iter_episodes(path, topics=["/observation", "/tactile/pac"]))
    assert err.value.channel == "/tactile/pac" and "/observation" in str(err.value)


def test_when_a_message_shape_mismatches_its_schema_expect_shape_mismatch_error(recording, tmp_path):
    path, _ = recording
    out = tmp_path / "shape.mcap"

    def corrupt(w, cid):
        def hook(ch, m):
            if ch.topic == "/observation":  # declared [6] float32: write [5]
                return TensorView(episode=0, step=3).SerializeToString() + tensor_head((5,), 20) + bytes(20)
            return m.data
        return hook

    _copy_with(path, out, corrupt)
    with pytest.raises(ShapeMismatchError) as err:
        list(iter_episodes(out))
    assert err.value.channel == "/observation" and err.value.offset is not None and "[5]" in str(err.value)


def test_when_a_key_changes_shape_between_writes_expect_shape_mismatch_error(tmp_path):
    data = make_episodes(1, 4)
    with Recorder(tmp_path / "r.mcap") as rec:
        rec.write(data)
        wrong = data.clone()
        wrong.set("observation", torch.zeros(1, 4, 7))
        wrong.set(("next", "observation"), torch.zeros(1, 4, 7))
        with pytest.raises(ShapeMismatchError) as err:
            rec.write(wrong)
    assert err.value.channel == "/observation" and "[7]" in str(err.value) and "[6]" in str(err.value)
    eps, lost = _read(tmp_path / "r.mcap")
    assert len(eps) == 1 and not lost  # what was written before is intact


def test_when_writing_after_close_expect_recorder_closed_error(tmp_path):
    rec = Recorder(tmp_path / "r.mcap")
    rec.close()
    with pytest.raises(RecorderClosedError) as err:
        rec.write(make_episodes(1, 2))
    assert err.value.path == tmp_path / "r.mcap"


def test_when_time_key_is_missing_expect_wall_clock_log_times(tmp_path):
    data = make_episodes(1, 3).exclude("time", ("next", "time"))
    import time

    t0 = time.time_ns()
    with Recorder(tmp_path / "r.mcap") as rec:
        rec.write(data)
    with open(tmp_path / "r.mcap", "rb") as f:
        times = [m.log_time for _, _, m in make_reader(f).iter_messages()]
    assert all(t0 <= t <= time.time_ns() for t in times)
    (e,) = list(iter_episodes(tmp_path / "r.mcap"))
    assert_bit_exact(e.td, data[0])


@pytest.mark.parametrize("content", [b"my thesis notes\n", b""])
def test_when_the_recording_path_holds_a_foreign_file_expect_refusal_and_file_kept(tmp_path, content):
    path = tmp_path / "notes.mcap"
    path.write_bytes(content)
    with pytest.raises(FileExistsError, match=rf"{path}: exists"):
        Recorder(path)
    assert path.read_bytes() == content


def test_when_overwrite_is_asked_for_expect_the_file_replaced_by_a_readable_recording(tmp_path):
    path = tmp_path / "old.mcap"
    path.write_bytes(b"stale")
    with Recorder(path, overwrite=True) as rec:
        rec.write(make_episodes(1, 3, seed=0)[0])
    assert len(list(iter_episodes(path))) == 1


def test_when_a_value_is_not_a_tensor_expect_one_warning_naming_the_key_and_the_rest_recorded(tmp_path):
    from tensordict import NonTensorData, NonTensorStack

    td = make_episodes(1, 4)[0]
    td.set("label", NonTensorStack(*[NonTensorData("hi") for _ in range(4)]))
    path = tmp_path / "nt.mcap"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with Recorder(path, time_key=("time", "sim")) as rec:
            rec.write(td[:2])
            rec.write(td[2:])
    said = [str(w.message) for w in caught if "not a tensor" in str(w.message)]
    assert len(said) == 1 and "('label',)" in said[0], said  # once, naming the key (it used to pass unseen)
    (ep,) = list(iter_episodes(path))
    assert ep.length == 4 and "label" not in ep.td.keys()


def test_when_absolute_log_times_fall_before_the_epoch_expect_that_error_and_a_complete_file(tmp_path):
    td = make_episodes(1, 3)
    td["time", "sim"] -= 5.0
    td["next", "time", "sim"] -= 5.0
    path = tmp_path / "epoch.mcap"
    with pytest.raises(RecordingError, match="before the epoch"):  # not hidden by an error from close()
        with Recorder(path, time_key=("time", "sim"), timeline="absolute") as rec:
            rec.write(td)
    assert inspect_recording(path)["status"] == "complete" and list(iter_episodes(path)) == []


def test_when_dataset_topics_mix_strings_and_key_tuples_expect_them_read_as_iter_episodes_reads_them(tmp_path):
    path = tmp_path / "topics.mcap"
    with Recorder(path) as rec:
        rec.write(make_episodes(2, 4))
    topics = ["observation", ("next", "reward")]
    ds = McapDataset(path, root=tmp_path / "ds", topics=topics)
    want = next(iter(iter_episodes(path, topics=topics))).td
    assert set(ds.storage[:].keys(True, True)) >= set(want.keys(True, True))
    assert len(ds) == 8


def test_when_a_channel_record_comes_before_its_schema_expect_the_channel_still_known(recording, tmp_path):
    """Against the MCAP spec (schemas first), but a foreign writer may do it: scan pairs them when the schema comes."""
    src, _ = recording
    out = tmp_path / "order.mcap"
    with open(src, "rb") as f, open(out, "wb") as g:
        reader = make_reader(f)
        summary = reader.get_summary()
        w = Writer(g, compression=CompressionType.ZSTD, chunk_size=2048)
        w.start()
        ids = {cid: w.register_channel(c.topic, c.message_encoding, c.schema_id, dict(c.metadata))
               for cid, c in summary.channels.items()}
        for sid in sorted(summary.schemas):
            s = summary.schemas[sid]
            assert w.register_schema(s.name, s.encoding, s.data) == sid
        for _, _, m in reader.iter_messages(log_time_order=False):
            w.add_message(ids[m.channel_id], log_time=m.log_time, publish_time=m.publish_time, data=m.data)
        w.finish()
    cut = tmp_path / "order_cut.mcap"
    cut.write_bytes(out.read_bytes()[:-300])  # no summary: the data section's order is all there is
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RecordingLossWarning)
        info = inspect_recording(cut)
        assert all(c["tactrl"] for c in info["channels"]), info["channels"]
        assert len(list(iter_episodes(cut))) == len(list(iter_episodes(src))) == 4


def test_a_recording_error_keeps_its_context_and_notes_through_pickling(tmp_path):
    import pickle

    err = CorruptChunkError("chunk skipped: bad CRC", path=tmp_path / "r.mcap", channel="/observation", offset=4096)
    err.add_note("while reading episode 3")
    back = pickle.loads(pickle.dumps(err))
    assert type(back) is CorruptChunkError and str(back) == str(err)
    assert (back.path, back.channel, back.offset, back.detail) == (err.path, "/observation", 4096, err.detail)
    assert back.__notes__ == ["while reading episode 3"]


def test_a_file_cut_between_two_records_says_what_was_lost_not_the_0_bytes_after_it(recording, tmp_path):
    from tactrl.record._reader import ScanReport, scan

    data = recording[0].read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:len(data) * 2 // 3])
    list(scan(cut, report := ScanReport(cut)))
    cut.write_bytes(data[:report.end_offset])  # now it ends exactly where a record ends, as after most SIGKILLs
    list(scan(cut, report := ScanReport(cut)))
    assert not report.complete and report.lost_bytes == 0
    [line] = report.loss_messages()
    assert "not finished" in line and "ends on a record boundary" in line and "the 0 bytes" not in line


def test_a_file_of_the_magic_alone_loses_no_byte_of_it(recording, tmp_path):
    from tactrl.record._reader import ScanReport, scan

    cut = tmp_path / "magic.mcap"
    cut.write_bytes(recording[0].read_bytes()[:8])  # the writer was killed right after opening the file
    list(scan(cut, report := ScanReport(cut)))
    assert (report.end_offset, report.lost_bytes, report.messages) == (8, 0, 0)
    assert "up to byte 8 of 8" in report.loss_messages()[0]


@pytest.mark.parametrize("axis,shape", [(2, (2, 22)), (-1, (2, 0))])
def test_when_a_multirate_axis_is_past_the_rank_or_holds_no_samples_expect_an_error_naming_the_key(tmp_path, axis,
                                                                                                   shape):
    data = make_episodes(1, 3)[0]
    for where in ((), ("next",)):
        data.set((*where, "tactile", "pac"), torch.zeros(3, *shape))
    with Recorder(tmp_path / "r.mcap", multirate={"tactile/pac": (axis, 2200.0)}) as rec:
        with pytest.raises(ShapeMismatchError, match=r"multirate key tactile/pac: axis .* (past the key's rank|no samples)"):
            rec.write(data)
    assert list(iter_episodes(tmp_path / "r.mcap")) == []  # the file is still complete, and holds nothing


def test_when_an_attachment_file_is_missing_expect_the_error_and_no_recording_left(tmp_path):
    with pytest.raises(FileNotFoundError, match="notes.txt"):
        Recorder(tmp_path / "r.mcap", attachments=[tmp_path / "notes.txt"])
    assert not (tmp_path / "r.mcap").exists()


@pytest.mark.parametrize("item,error", [(("a.txt", "text", "text/plain"), TypeError), (("a.txt", b"x"), TypeError),
                                        (("params.json", b"{}", "application/json"), ValueError)])
def test_when_an_attachment_is_malformed_or_named_twice_expect_an_error_naming_it_and_no_file(tmp_path, item, error):
    with pytest.raises(error, match=r"attachment .*a\.txt|attachment name 'params\.json' given twice"):
        Recorder(tmp_path / "new" / "r.mcap", params={"k": 1}, attachments=[item])
    assert not (tmp_path / "new").exists()  # not even the folder


def _records(path):
    """(offset, record) of every top-level record (chunks whole)."""
    from mcap.stream_reader import StreamReader

    with open(path, "rb") as f:
        f.read(8)
        pos, out = 8, []
        for rec in StreamReader(f, skip_magic=True, emit_chunks=True).records:
            out.append((pos, rec))
            pos = f.tell()
    return out


def test_when_a_chunk_length_field_is_damaged_expect_a_typed_cut_not_an_overflow_error(recording, tmp_path):
    from mcap.records import Chunk

    path, data = recording
    raw = bytearray(path.read_bytes())
    offset, chunk = next((o, r) for o, r in _records(path) if isinstance(r, Chunk))
    # opcode, record length, start/end time, uncompressed size, CRC, compression string; then the records
    # length, whose top byte set asks for ~2**63 bytes
    raw[offset + 1 + 8 + 8 + 8 + 8 + 4 + 4 + len(chunk.compression) + 7] ^= 0x80
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(raw))
    eps, lost = _read(bad)  # the summary still names the channels; the data from the damaged chunk on is lost
    assert lost and all(not e.complete or e.td is not None for e in eps)
    with pytest.raises(RecordingError):
        list(iter_episodes(bad, strict=True))


def test_when_a_summary_record_is_damaged_into_a_message_expect_it_ignored_and_the_data_whole(recording, tmp_path):
    from mcap.records import Channel, DataEnd

    path, data = recording
    records = _records(path)
    end = next(i for i, (_, r) in enumerate(records) if isinstance(r, DataEnd))
    offset = next(o for o, r in records[end:] if isinstance(r, Channel))
    raw = bytearray(path.read_bytes())
    raw[offset] ^= 0x01  # the summary's copy of a channel: opcode 0x04 (Channel) -> 0x05 (Message)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(raw))
    eps, lost = _read(bad)
    assert len(eps) == len(data) and all(e.complete for e in eps)
    for e in eps:
        assert_bit_exact(e.td, data[e.episode])
    assert any("summary section CRC mismatch" in m for m in lost), lost


def test_when_an_unchecked_message_has_a_damaged_shape_expect_shape_mismatch_error(tmp_path):
    path = tmp_path / "bare.mcap"
    with Recorder(path, chunked=False, crc=False) as rec:  # bare messages, no CRC: damage reaches the decoder
        rec.write(make_episodes(1, 5)[0])
    raw = path.read_bytes()
    at = raw.index(tensor_head((5, 2), 40))  # the markers' shape field in the first message holding it
    for offset in range(at, at + 6):
        damaged = bytearray(raw)
        damaged[offset] ^= 0x80
        (tmp_path / "bad.mcap").write_bytes(bytes(damaged))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with pytest.raises(ShapeMismatchError, match="/tactile/markers"):
                list(iter_episodes(tmp_path / "bad.mcap"))


@pytest.mark.parametrize("td", [
    lambda: {"a/b": torch.zeros(4, 1), "a": {"b": torch.ones(4, 1)}},  # two keys, one topic
    lambda: {"next/x": torch.zeros(4, 1)},                              # a slash inside one key
    lambda: {"tactrl": {"episode": torch.zeros(4, 1)}},                 # tactrl's own episode channel
], ids=["slash_key_and_nested_key", "slash_key", "episode_topic"])
def test_when_two_keys_would_share_a_topic_expect_an_error_naming_the_key_and_no_data_lost_silently(tmp_path, td):
    from tensordict import TensorDict

    with Recorder(tmp_path / "r.mcap") as rec:
        with pytest.raises(RecordingError, match="topic .* is taken"):
            rec.write(TensorDict(td(), [4]))
    assert list(iter_episodes(tmp_path / "r.mcap")) == []


def test_when_a_multirate_window_is_longer_than_the_episode_gap_expect_it_recorded(tmp_path):
    from tensordict import TensorDict

    x = torch.randn(3, 30)
    td = TensorDict({"x": x, "time": {"sim": torch.arange(3, dtype=torch.float64) * 2.0}}, [3])
    with Recorder(tmp_path / "r.mcap", multirate={"x": (0, 20.0)}, episode_gap_s=1.0) as rec:  # 1.45 s per step
        rec.write(td)
    (ep,) = iter_episodes(tmp_path / "r.mcap")
    assert torch.equal(ep.td["x"], x)
