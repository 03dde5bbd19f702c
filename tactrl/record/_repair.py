"""``recover`` (rewrite a damaged recording whole) and ``inspect_recording`` (what ``mcap_info`` prints)."""

from __future__ import annotations

import json
from collections import defaultdict
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from mcap.writer import CompressionType, Writer

from ._errors import RecordingError
from ._reader import ChannelInfo, ScanReport, scan
from ._schema import EPISODE_METADATA, decode_episode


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


def recover(path: str | Path, out_path: str | Path, *, chunk_size: int = 64 * 1024,
            compression: str = "zstd") -> RecoveryReport:
    """Rewrite every readable record of ``path`` (e.g. a file whose writer was killed) into a finished
    MCAP file ``out_path`` with index and summary; returns what was kept and what was lost.

    Channels, schemas, metadata and attachments are kept (ids renumbered in order of appearance);
    a ``tactrl.recovery`` metadata record notes the source and the loss. ``out_path`` must differ
    from ``path``. On failure (e.g. ``RecordingError`` for a file that is not MCAP) nothing is written.
    """
    path, out_path = Path(path), Path(out_path)
    if path.resolve() == out_path.resolve():
        raise RecordingError("recover: out_path must differ from path", path=path)
    report = ScanReport(path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_path.with_name(f".{out_path.name}.tmp")
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    pending_channels: dict[int, Any] = {}
    schemas: dict[int, Any] = {}
    begun, ended = set(), set()
    comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[compression]
    try:
        with open(tmp, "wb") as fh:
            w = Writer(fh, chunk_size=chunk_size, compression=comp)
            w.start(profile="", library="tactrl recover")

            def channel_id(old: int) -> int | None:
                if old in channel_ids:
                    return channel_ids[old]
                ch = pending_channels.get(old)
                if ch is None:
                    return None
                sid = 0
                if ch.schema_id:
                    if ch.schema_id not in schema_ids:
                        s = schemas.get(ch.schema_id)
                        if s is None:
                            return None
                        schema_ids[ch.schema_id] = w.register_schema(s.name, s.encoding, s.data)
                    sid = schema_ids[ch.schema_id]
                channel_ids[old] = w.register_channel(ch.topic, ch.message_encoding, sid, dict(ch.metadata))
                return channel_ids[old]

            n_msgs = 0
            for item in scan(path, report):
                kind = item[0]
                if kind == "schema":
                    schemas.setdefault(item[1].id, item[1])
                elif kind == "channel":
                    pending_channels.setdefault(item[1].id, item[1])
                elif kind == "message":
                    m = item[1]
                    cid = channel_id(m.channel_id)
                    if cid is None:
                        continue
                    ch = pending_channels[m.channel_id]
                    if ch.metadata.get("tactrl.role") == "episode":
                        try:
                            ev = decode_episode(m.data)
                            (begun if ev["event"] == "begin" else ended).add(ev["episode"])
                        except (ValueError, IndexError):
                            pass
                    w.add_message(cid, m.log_time, m.data, m.publish_time, m.sequence)
                    n_msgs += 1
                elif kind == "metadata":
                    w.add_metadata(item[1].name, dict(item[1].metadata))
                elif kind == "attachment":
                    a = item[1]
                    w.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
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
    """Channels (topic, schema, dtype, shape, role, messages, rate), episodes, status and loss of a recording."""
    path = Path(path)
    report = ScanReport(path)
    schemas: dict[int, Any] = {}
    channels: dict[int, ChannelInfo] = {}
    counts: dict[int, int] = defaultdict(int)
    last: dict[tuple[int, int], int] = {}
    span: dict[int, list[int]] = defaultdict(lambda: [0, 0])  # intervals within episodes: count, total ns
    t_min, t_max = None, None
    begun, ended, metadata, attachments = set(), set(), [], []
    from ._schema import parse_fields

    for item in scan(path, report):
        kind = item[0]
        if kind == "schema":
            schemas[item[1].id] = item[1]
        elif kind == "channel" and item[1].id not in channels:
            channels[item[1].id] = ChannelInfo.build(item[1], schemas.get(item[1].schema_id))
        elif kind == "message":
            m = item[1]
            counts[m.channel_id] += 1
            t_min = m.log_time if t_min is None else min(t_min, m.log_time)
            t_max = m.log_time if t_max is None else max(t_max, m.log_time)
            ch = channels.get(m.channel_id)
            if ch is None:
                continue
            if ch.role == "episode":
                try:
                    ev = decode_episode(m.data)
                    (begun if ev["event"] == "begin" else ended).add(ev["episode"])
                except (ValueError, IndexError):
                    pass
                continue
            try:
                ep = int(parse_fields(m.data).get(1, 0)) if ch.known else 0
            except (ValueError, IndexError):
                ep = 0
            prev = last.get((m.channel_id, ep))
            if prev is not None and m.log_time > prev:
                span[m.channel_id][0] += 1
                span[m.channel_id][1] += m.log_time - prev
            last[(m.channel_id, ep)] = m.log_time
        elif kind == "metadata":
            if item[1].name != EPISODE_METADATA:
                metadata.append(item[1].name)
        elif kind == "attachment":
            attachments.append({"name": item[1].name, "media_type": item[1].media_type, "bytes": len(item[1].data)})
    rows = []
    for cid, ch in sorted(channels.items()):
        n_int, total = span[cid]
        rows.append({
            "id": cid, "topic": ch.topic, "schema": ch.schema_name, "encoding": ch.message_encoding,
            "role": ch.role or "?", "dtype": str(ch.dtype).removeprefix("torch.") if ch.dtype else "",
            "shape": list(ch.shape), "message_shape": list(ch.msg_shape), "messages": counts.get(cid, 0),
            "rate_hz": (n_int / (total / 1e9)) if total else None, "tactrl": ch.known,
        })
    return {
        "path": str(path), "bytes": report.size, "status": report.status, "complete": report.complete,
        "messages": report.messages, "chunks": report.chunks, "bad_chunks": len(report.bad_chunks),
        "readable_until": report.end_offset, "bytes_lost": report.lost_bytes,
        "episodes": {"begun": len(begun), "ended": len(ended), "cut": len(begun - ended)},
        "log_time_s": [None if t_min is None else t_min / 1e9, None if t_max is None else t_max / 1e9],
        "channels": rows, "metadata": sorted(set(metadata)), "attachments": attachments,
        "loss": report.loss_messages(),
    }
