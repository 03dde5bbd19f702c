"""``recover`` (rewrite a damaged recording whole) and ``inspect_recording`` (what ``mcap_info`` prints).

``recover`` writes with mcap's own ``Writer``, not foxglove-sdk: it copies records as they are (channel
ids, publish times and sequence numbers included), which the SDK's ``Channel.log`` cannot express.
"""

from __future__ import annotations

import json
import math
import warnings
from contextlib import suppress
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from google.protobuf.message import DecodeError
from mcap.writer import CompressionType, Writer

from ._errors import RecordingError
from ._reader import ScanReport, iter_episodes, scan, summary_channels
from ._schema import EPISODE_METADATA, Episode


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
    summary_channels(path, report)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_path.with_name(f".{out_path.name}.tmp")
    sids, ids, events = {}, {}, {"begin": set(), "end": set()}

    def register(w: Writer) -> None:  # every channel read so far, with messages or not (an episode names them all)
        for cid, info in report.channels.items():
            ch, s = info.channel, info.schema
            if cid in ids or (ch.schema_id and s is None):  # no schema (yet, or lost with a chunk): not yet
                continue
            if ch.schema_id and ch.schema_id not in sids:
                sids[ch.schema_id] = w.register_schema(s.name, s.encoding, s.data)
            ids[cid] = w.register_channel(ch.topic, ch.message_encoding, sids.get(ch.schema_id, 0), dict(ch.metadata))

    try:
        with open(tmp, "wb") as fh:
            w = Writer(fh, chunk_size=chunk_size, compression=CompressionType[compression.upper()])
            w.start(profile="", library="tactrl recover")
            n_msgs = 0
            seen = None
            for msg, _ in scan(path, report):
                if seen != (len(report.channels), len(report.schemas)):  # a channel or schema read since
                    seen = (len(report.channels), len(report.schemas))
                    register(w)
                if msg.channel_id not in ids:
                    continue
                ch = report.channels[msg.channel_id].channel
                if ch.metadata.get("tactrl.role") == "episode":
                    with suppress(DecodeError):
                        ev = Episode.FromString(msg.data)
                        events.get(ev.event, set()).add(ev.episode)
                w.add_message(ids[msg.channel_id], msg.log_time, msg.data, msg.publish_time, msg.sequence)
                n_msgs += 1
            register(w)
            for m in report.metadata:
                w.add_metadata(m.name, dict(m.metadata))
            for a in report.attachments:
                w.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
            rep = RecoveryReport(str(path), str(out_path), report.complete, n_msgs, report.chunks,
                                 len(report.bad_chunks), report.end_offset, report.lost_bytes, len(events["end"]),
                                 len(events["begin"] - events["end"]))
            w.add_metadata("tactrl.recovery", {k: str(v) for k, v in rep.to_dict().items()}
                           | {"loss": json.dumps(report.loss_messages())})
            w.finish()
        tmp.replace(out_path)
    finally:  # on any failure (an unreadable file, a full disk, ^C) leave no temp file behind
        tmp.unlink(missing_ok=True)
    return rep


def inspect_recording(path: str | Path) -> dict[str, Any]:
    """Channels (topic, schema, dtype, shape, role, messages, rate), episodes, status and loss of a recording;
    ``lost`` says in steps and seconds what ``McapDataset`` cannot read back. One read, as McapDataset's."""
    path = Path(path)
    report = ScanReport(path, log_times={})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        kept = sum(e.length for e in iter_episodes(path, count_only=True, report=report))
    rows, spans = [], []
    for cid, ch in sorted(report.channels.items()):
        t = np.frombuffer(report.log_times.get(cid, b""), dtype=np.int64)
        gaps = np.diff(t)[np.diff(t) > 0]  # the median gap: robust to the gaps between episodes
        spans += [(t.min(), t.max())] if len(t) else []
        rows.append({
            "id": cid, "topic": ch.topic, "schema": ch.schema.name if ch.schema else "",
            "encoding": ch.channel.message_encoding, "role": ch.role or "?",
            "dtype": str(ch.dtype).removeprefix("torch.") if ch.dtype else "",
            "shape": list(ch.shape), "message_shape": list(ch.msg_shape), "messages": len(t),
            "rate_hz": 1e9 / float(np.median(gaps)) if len(gaps) and ch.role != "episode" else None,
            "tactrl": ch.known})
    begun, ended = report.episodes["begin"], report.episodes["end"]
    info = next((dict(m.metadata) for m in reversed(report.metadata) if m.name == "tactrl"), {})
    # steps and seconds lost as McapDataset sees them: steps dropped from damaged or cut-off episodes, and for
    # an unfinished file a bound on what the open chunk held (its size over this file's bytes per step)
    rates = [r["rate_hz"] for r in rows if r["rate_hz"] and r["role"] == "state" and r["tactrl"]]
    dt = 1.0 / min(rates) if rates else math.nan
    dropped = sum(max(seen - k, 0) for _, k, seen in report.dropped)
    lost = {"steps": dropped, "seconds": dropped * dt, "steps_readable": kept, "step_s": dt}
    lines = [f"{path}: episode {e}: McapDataset keeps {k} steps ({k * dt:.3g} s), drops {seen - k} "
             f"({(seen - k) * dt:.3g} s)" for e, k, seen in report.dropped if seen > k or not report.complete]
    if not report.complete and kept + dropped and info.get("chunk_size", "").isdigit():
        per_step = report.message_bytes / (kept + dropped)
        bound = math.ceil(int(info["chunk_size"]) / per_step)
        lost.update(open_chunk_steps_max=bound, open_chunk_seconds_max=bound * dt)
        lines.append(f"{path}: the writer stopped with a chunk open: up to {bound} more steps ({bound * dt:.3g} s; "
                     f"{info['chunk_size']} B chunks at ~{per_step:.0f} B per step) never reached the disk")
    return {
        "path": str(path), "bytes": report.size, "status": report.status, "complete": report.complete,
        "summary_ok": report.summary_error is None, "messages": report.messages, "chunks": report.chunks,
        "bad_chunks": len(report.bad_chunks), "readable_until": report.end_offset, "bytes_lost": report.lost_bytes,
        "episodes": {"begun": len(begun), "ended": len(ended), "cut": len(begun - ended)},
        "log_time_s": [min(s[0] for s in spans) / 1e9, max(s[1] for s in spans) / 1e9] if spans else [None, None],
        "channels": rows, "metadata": sorted({m.name for m in report.metadata if m.name != EPISODE_METADATA}),
        "attachments": [{"name": a.name, "media_type": a.media_type, "bytes": len(a.data)} for a in report.attachments],
        "lost": lost, "loss": report.loss_messages() + lines,
    }
