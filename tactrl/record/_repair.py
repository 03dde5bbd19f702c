"""``recover`` (rewrite a damaged recording whole) and ``inspect_recording`` (what ``mcap_info`` prints).

``recover`` writes with mcap's own ``Writer``, not foxglove-sdk: it copies records as they are (channel
ids, publish times and sequence numbers included), which the SDK's ``Channel.log`` cannot express.
"""

from __future__ import annotations

import json
import math
import warnings
from collections import defaultdict
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from google.protobuf.message import DecodeError
from mcap.writer import CompressionType, Writer

from ._errors import RecordingError
from ._reader import ChannelInfo, ScanReport, check_summary, iter_episodes, scan
from ._schema import EPISODE_METADATA, TensorView, decode_episode


@dataclass
class RecoveryReport:
    """How much of ``source`` made it into ``out``."""

    source: str
    out: str
    source_complete: bool
    messages: int
    chunks: int
    bad_chunks: int
    bytes_read: int
    bytes_lost: int
    episodes_ended: int
    episodes_cut: int

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _events(msg, ch, begun: set, ended: set) -> None:
    try:
        ev = decode_episode(msg.data)
        (begun if ev["event"] == "begin" else ended).add(ev["episode"])
    except DecodeError:
        pass


def recover(path: str | Path, out_path: str | Path, *, chunk_size: int = 64 * 1024,
            compression: str = "zstd") -> RecoveryReport:
    """Rewrite every readable record of ``path`` (e.g. a file whose writer was killed) into a finished MCAP
    file ``out_path`` with index and summary; returns what was kept and what was lost.

    Channels, schemas, metadata and attachments are kept (ids renumbered in order of appearance); a
    ``tactrl.recovery`` metadata record notes the source and the loss. ``out_path`` must differ from
    ``path``. On failure (e.g. ``RecordingError`` for a file that is not MCAP) nothing is written.
    """
    path, out_path = Path(path), Path(out_path)
    if path.resolve() == out_path.resolve():
        raise RecordingError("recover: out_path must differ from path", path=path)
    report = ScanReport(path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_path.with_name(f".{out_path.name}.tmp")
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    schemas, pending, begun, ended = {}, {}, set(), set()
    comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[compression]
    try:
        with open(tmp, "wb") as fh:
            w = Writer(fh, chunk_size=chunk_size, compression=comp)
            w.start(profile="", library="tactrl recover")

            def channel_id(old: int) -> int | None:
                ch = pending.get(old)
                if old not in channel_ids and ch is not None:
                    if ch.schema_id and ch.schema_id not in schema_ids:
                        s = schemas.get(ch.schema_id)
                        if s is None:
                            return None
                        schema_ids[ch.schema_id] = w.register_schema(s.name, s.encoding, s.data)
                    channel_ids[old] = w.register_channel(ch.topic, ch.message_encoding,
                                                          schema_ids.get(ch.schema_id, 0), dict(ch.metadata))
                return channel_ids.get(old)

            n_msgs = 0
            for kind, rec, *_ in scan(path, report):
                if kind == "schema":
                    schemas.setdefault(rec.id, rec)
                elif kind == "channel":
                    pending.setdefault(rec.id, rec)
                elif kind == "message" and (cid := channel_id(rec.channel_id)) is not None:
                    if pending[rec.channel_id].metadata.get("tactrl.role") == "episode":
                        _events(rec, None, begun, ended)
                    w.add_message(cid, rec.log_time, rec.data, rec.publish_time, rec.sequence)
                    n_msgs += 1
                elif kind == "metadata":
                    w.add_metadata(rec.name, dict(rec.metadata))
                elif kind == "attachment":
                    w.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data)
            rep = RecoveryReport(str(path), str(out_path), report.complete, n_msgs, report.chunks,
                                 len(report.bad_chunks), report.end_offset, report.lost_bytes, len(ended),
                                 len(begun - ended))
            w.add_metadata("tactrl.recovery", {k: str(v) for k, v in rep.to_dict().items()}
                           | {"loss": json.dumps(report.loss_messages())})
            w.finish()
        tmp.replace(out_path)
    finally:  # on any failure (an unreadable file, a full disk, ^C) leave no temp file behind
        tmp.unlink(missing_ok=True)
    return rep


def inspect_recording(path: str | Path) -> dict[str, Any]:
    """Channels (topic, schema, dtype, shape, role, messages, rate), episodes, status and loss of a recording;
    ``lost`` says in steps and seconds what ``McapDataset`` cannot read back."""
    path = Path(path)
    report = ScanReport(path)
    _, report.summary_error = check_summary(path)
    schemas, channels = {}, {}
    counts: dict[int, int] = defaultdict(int)
    last: dict[tuple[int, int], int] = {}
    span: dict[int, list[int]] = defaultdict(lambda: [0, 0])  # intervals within episodes: count, total ns
    t_min = t_max = None
    begun, ended, metadata, attachments, info = set(), set(), [], [], {}
    message_bytes = 0
    for kind, rec, *_ in scan(path, report):
        if kind == "schema":
            schemas[rec.id] = rec
        elif kind == "channel" and rec.id not in channels:
            channels[rec.id] = ChannelInfo.build(rec, schemas.get(rec.schema_id))
        elif kind == "message":
            counts[rec.channel_id] += 1
            message_bytes += len(rec.data) + 31  # as the record sits in a chunk, before compression
            t_min = rec.log_time if t_min is None else min(t_min, rec.log_time)
            t_max = rec.log_time if t_max is None else max(t_max, rec.log_time)
            ch = channels.get(rec.channel_id)
            if ch is None:
                continue
            if ch.role == "episode":
                _events(rec, ch, begun, ended)
                continue
            try:
                ep = TensorView.FromString(rec.data).episode if ch.known else 0
            except DecodeError:
                ep = 0
            prev = last.get((rec.channel_id, ep))
            if prev is not None and rec.log_time > prev:
                span[rec.channel_id][0] += 1
                span[rec.channel_id][1] += rec.log_time - prev
            last[(rec.channel_id, ep)] = rec.log_time
        elif kind == "metadata":
            if rec.name == "tactrl":
                info = dict(rec.metadata)
            if rec.name != EPISODE_METADATA:
                metadata.append(rec.name)
        elif kind == "attachment":
            attachments.append({"name": rec.name, "media_type": rec.media_type, "bytes": len(rec.data)})
    rows = []
    for cid, ch in sorted(channels.items()):
        n_int, total = span[cid]
        rows.append({
            "id": cid, "topic": ch.topic, "schema": ch.schema_name, "encoding": ch.message_encoding,
            "role": ch.role or "?", "dtype": str(ch.dtype).removeprefix("torch.") if ch.dtype else "",
            "shape": list(ch.shape), "message_shape": list(ch.msg_shape), "messages": counts.get(cid, 0),
            "rate_hz": (n_int / (total / 1e9)) if total else None, "tactrl": ch.known})
    lost, loss_lines = _loss(path, rows, info, message_bytes, report)
    return {
        "path": str(path), "bytes": report.size, "status": report.status, "complete": report.complete,
        "summary_ok": report.summary_error is None, "messages": report.messages, "chunks": report.chunks,
        "bad_chunks": len(report.bad_chunks), "readable_until": report.end_offset, "bytes_lost": report.lost_bytes,
        "episodes": {"begun": len(begun), "ended": len(ended), "cut": len(begun - ended)},
        "log_time_s": [None if t_min is None else t_min / 1e9, None if t_max is None else t_max / 1e9],
        "channels": rows, "metadata": sorted(set(metadata)), "attachments": attachments, "lost": lost,
        "loss": report.loss_messages() + loss_lines,
    }


def _loss(path: Path, rows, info: dict, message_bytes: int, report: ScanReport) -> tuple[dict, list[str]]:
    """Steps and seconds lost as McapDataset sees them: steps dropped from damaged or cut-off episodes, and
    for an unfinished file a bound on what the open chunk held (its size over this file's bytes per step)."""
    rates = [r["rate_hz"] for r in rows if r["rate_hz"] and r["role"] == "state" and r["tactrl"]]
    dt = 1.0 / min(rates) if rates else math.nan
    episodes = ScanReport(path)
    kept = 0
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            kept = sum(e.length for e in iter_episodes(path, count_only=True, report=episodes))
    except RecordingError:
        pass
    dropped = sum(max(seen - k, 0) for _, k, seen in episodes.dropped)
    lost = {"steps": dropped, "seconds": dropped * dt, "steps_readable": kept, "step_s": dt}
    lines = [f"{path}: episode {e}: McapDataset keeps {k} steps ({k * dt:.3g} s), drops {seen - k} "
             f"({(seen - k) * dt:.3g} s)" for e, k, seen in episodes.dropped if seen > k or not report.complete]
    steps_seen = kept + dropped
    if not report.complete and steps_seen and info.get("chunk_size", "").isdigit():
        per_step = message_bytes / max(steps_seen, 1)
        bound = math.ceil(int(info["chunk_size"]) / per_step)
        lost.update(open_chunk_steps_max=bound, open_chunk_seconds_max=bound * dt)
        lines.append(f"{path}: the writer stopped with a chunk open: up to {bound} more steps ({bound * dt:.3g} s; "
                     f"{info['chunk_size']} B chunks at ~{per_step:.0f} B per step) never reached the disk")
    return lost, lines
