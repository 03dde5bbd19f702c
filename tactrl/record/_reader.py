"""Reading recordings back: mcap's reader API for finished files, a damage-tolerant scan where it stops.

A finished file whose summary CRC checks out is read with mcap's ``make_reader``: ``get_summary()`` for
channels, ``iter_metadata()``, and ``iter_messages(topics, start_time, end_time)``, which skips chunks by
topic and time unread. mcap's seeking reader cannot skip a damaged chunk (it raises at the first bad
CRC) nor read a file without a footer, so those — a killed writer's file, a flipped bit, a summary whose
CRC does not match (its channel copies could name the wrong key) — are read by :func:`scan`, a walk over
mcap's ``StreamReader`` that checks each chunk with ``breakup_chunk``, skips a bad one with a warning and
keeps every record before a cut. Episodes already returned by the seeking pass are not returned twice.
"""

from __future__ import annotations

import json
import os
import struct
import warnings
import zlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from google.protobuf.message import DecodeError
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Chunk, DataEnd, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from tensordict import TensorDict

from ._errors import (
    CorruptChunkError, MissingChannelError, RecordingError, RecordingLossWarning, ShapeMismatchError,
    TruncatedRecordingError, UnknownSchemaError,
)
from ._schema import (
    ENCODING, EPISODE_METADATA, EPISODE_SCHEMA, EPISODE_TOPIC, TensorView, decode_episode, from_wire,
    kind_of_schema, parse_shape, shape_bytes, torch_dtype,
)

Key = tuple[str, ...]
_LIMIT = 1 << 30
_MAGIC = b"\x89MCAP0\r\n"
_READ_ERRORS = (McapError, struct.error, ValueError, EOFError, UnicodeDecodeError, MemoryError)


def recording_files(paths: str | Path | Iterable[str | Path]) -> list[Path]:
    """A file, a folder (its ``*.mcap``, recursively, sorted) or a list of either -> files."""
    out: list[Path] = []
    for item in [paths] if isinstance(paths, (str, Path)) else list(paths):
        p = Path(item)
        if p.is_dir():
            found = sorted(p.rglob("*.mcap"))
            if not found:
                raise RecordingError("folder holds no .mcap recordings", path=p)
            out.extend(found)
        elif p.is_file():
            out.append(p)
        else:
            raise RecordingError("no such recording", path=p)
    return out


@dataclass
class ChannelInfo:
    """A channel as tactrl understands it (``known=False``: not a tactrl tensor channel)."""

    id: int
    topic: str
    schema_name: str
    message_encoding: str
    known: bool = False
    role: str = ""
    key: Key = ()
    dtype: torch.dtype | None = None
    shape: tuple[int, ...] = ()
    samples: int = 0
    axis: int | None = None
    wire: np.dtype | None = None
    msg_shape: tuple[int, ...] = ()
    msg_nbytes: int = 0
    shape_bytes: bytes = b""
    why_unknown: str = ""

    @classmethod
    def build(cls, channel: Channel, schema: Schema | None) -> ChannelInfo:
        info = cls(channel.id, channel.topic, schema.name if schema else "", channel.message_encoding)
        if schema is not None and schema.name == EPISODE_SCHEMA:
            info.known, info.role = True, "episode"
            return info
        kind = kind_of_schema(schema.name) if schema is not None else None
        if kind is None or channel.message_encoding != ENCODING or schema.encoding != ENCODING:
            info.why_unknown = (f"schema {schema.name!r} ({schema.encoding})" if schema is not None
                                else "no schema") + f", message encoding {channel.message_encoding!r}"
            return info
        meta = channel.metadata
        try:
            info.key, info.role = tuple(json.loads(meta["tactrl.key"])), meta["tactrl.role"]
            info.dtype = torch_dtype(meta["tactrl.dtype"])
            info.shape = info.msg_shape = tuple(int(s) for s in json.loads(meta["tactrl.shape"]))
            if "tactrl.sample_axis" in meta:
                info.axis = int(meta["tactrl.sample_axis"])
                info.samples = info.shape[info.axis]
                info.msg_shape = info.shape[:info.axis] + info.shape[info.axis + 1:]
        except (KeyError, ValueError, TypeError, IndexError) as err:
            info.why_unknown = f"schema {schema.name} without valid tactrl channel metadata ({err})"
            return info
        if info.role not in ("state", "root", "next"):
            info.why_unknown = f"unknown role {info.role!r}"
            return info
        info.wire, info.shape_bytes, info.known = kind.wire, shape_bytes(info.msg_shape), True
        info.msg_nbytes = int(np.prod(info.msg_shape, dtype=np.int64)) * kind.wire.itemsize
        return info


@dataclass
class BadChunk:
    offset: int
    reason: str
    compressed_bytes: int
    start_ns: int
    end_ns: int


@dataclass
class ScanReport:
    """What a read found: whether the file was finished, where reading stopped, what was lost."""

    path: Path
    size: int = 0
    complete: bool = False           # footer and closing magic read
    end_offset: int = 0              # end of the last record read whole
    error: str | None = None         # why reading stopped early
    chunks: int = 0
    messages: int = 0
    bad_chunks: list[BadChunk] = field(default_factory=list)
    summary_error: str | None = None  # the summary section failed its CRC: the data section was read instead
    dropped: list[tuple[int, int, int]] = field(default_factory=list)  # (episode, steps kept, steps seen)

    @property
    def lost_bytes(self) -> int:
        return 0 if self.complete else self.size - self.end_offset

    @property
    def status(self) -> str:
        return "complete" if self.complete and not self.bad_chunks and not self.summary_error else "recoverable"

    def loss_messages(self) -> list[str]:
        out = [] if self.complete else [
            f"{self.path}: recording not finished ({self.error}); read {self.messages} messages in {self.chunks} "
            f"chunks up to byte {self.end_offset} of {self.size}; the {self.lost_bytes} bytes after it (at most the "
            "chunk open when the writer stopped) are lost"]
        if self.summary_error:
            out.append(f"{self.path}: {self.summary_error}; read the data section instead of the summary")
        return out + [f"{self.path}: chunk at byte {b.offset} ({b.compressed_bytes} bytes, log time "
                      f"{b.start_ns / 1e9:.6f}..{b.end_ns / 1e9:.6f} s) skipped: {b.reason}" for b in self.bad_chunks]


def check_summary(path: Path) -> tuple[Any, str | None]:
    """``(summary, None)`` of a finished file whose summary CRC matches (``summary`` None if it has none);
    ``(None, why)`` where the summary's CRC does not match or the footer is unreadable."""
    try:
        with open(path, "rb") as f:
            size = os.fstat(f.fileno()).st_size
            if size < 2 * len(_MAGIC) + 29:
                return None, None
            f.seek(size - 37)
            tail = f.read(37)
            if tail[-8:] != _MAGIC or tail[0] != 0x02:
                return None, None
            start, offsets_start, crc = struct.unpack_from("<QQI", tail, 9)
            if start == 0:
                return None, None
            if crc:
                f.seek(start)
                got = zlib.crc32(f.read(size - 12 - start))
                if got != crc:
                    return None, (f"summary section CRC mismatch (footer says {crc:#010x}, bytes {start}..{size} "
                                  f"give {got:#010x})")
            f.seek(0)
            return make_reader(f).get_summary(), None
    except (*_READ_ERRORS, OSError) as err:
        return None, f"unreadable summary section ({err})"


def scan(path: str | Path, report: ScanReport | None = None, *, validate_crcs: bool = True,
         start_ns: int | None = None, end_ns: int | None = None, strict: bool = False,
         decode_chunks: bool = True) -> Iterator[tuple]:
    """Data-section records of ``path`` in file order: ``("schema", Schema)``, ``("channel", Channel)``,
    ``("message", Message, chunk_offset)``, ``("metadata", Metadata, offset)``, ``("attachment", Attachment,
    offset)``. A cut ends the scan and a bad chunk is skipped, both noted in ``report``; ``strict`` raises."""
    path = Path(path)
    report = report if report is not None else ScanReport(path)
    report.path = path
    with open(path, "rb") as f:
        report.size = os.fstat(f.fileno()).st_size
        head = f.read(len(_MAGIC))
        if head != _MAGIC:
            if len(head) < len(_MAGIC) and _MAGIC.startswith(head):
                raise TruncatedRecordingError(f"file ends after {len(head)} bytes, before the MCAP header",
                                              path=path, offset=len(head))
            raise RecordingError("not an MCAP file (bad magic)", path=path, offset=0)
        f.seek(0)
        records = StreamReader(f, emit_chunks=True, validate_crcs=False, record_size_limit=_LIMIT).records
        pos, in_summary = len(_MAGIC), False
        while True:
            try:
                rec = next(records)
            except StopIteration:
                break
            except _READ_ERRORS as err:
                report.error = (f"the file ends after its last whole record, at byte {pos}, without a footer"
                                if pos >= report.size else
                                f"the file ends inside a record starting at byte {pos} ({type(err).__name__})")
                if strict:
                    raise TruncatedRecordingError(f"recording not finished: {report.error}", path=path,
                                                  offset=pos) from err
                break
            start, pos = pos, f.tell()
            report.end_offset = pos
            if isinstance(rec, Chunk):
                if ((start_ns is not None and rec.message_end_time < start_ns) or not decode_chunks
                        or (end_ns is not None and rec.message_start_time >= end_ns)):
                    continue
                try:
                    inner = breakup_chunk(rec, validate_crc=validate_crcs)
                except Exception as err:  # CRCValidationError, a zstd/lz4 error, a malformed record inside
                    if strict:
                        raise CorruptChunkError(f"chunk skipped: {err or type(err).__name__}", path=path,
                                                offset=start) from err
                    report.bad_chunks.append(BadChunk(start, str(err) or type(err).__name__, len(rec.data),
                                                      rec.message_start_time, rec.message_end_time))
                    continue
                report.chunks += 1
                for r in inner:
                    yield from _item(r, start, report)
            elif isinstance(rec, DataEnd):
                in_summary = True  # the summary's copies of schemas and channels are not read here
            elif isinstance(rec, Footer):
                report.complete = True
            elif not (in_summary and isinstance(rec, (Schema, Channel))):
                yield from _item(rec, start, report)
        if not report.complete and report.error is None:
            report.error = f"the file ends after byte {pos} without a footer"


def _item(r, offset: int, report: ScanReport):
    if isinstance(r, Message):
        report.messages += 1
        yield ("message", r, offset)
    elif isinstance(r, (Schema, Channel)):
        yield (type(r).__name__.lower(), r)
    elif isinstance(r, (Metadata, Attachment)):
        yield (type(r).__name__.lower(), r, offset)


@dataclass
class EpisodeData:
    """One recorded episode (or the intact piece of a damaged one) as a TensorDict ``[L]``; ``complete`` is
    False where steps were lost (a cut-off or damaged recording)."""

    path: Path
    episode: int
    piece: int
    td: TensorDict | None
    length: int
    complete: bool
    reason: str
    traj_id: int
    mode: str
    roles: dict[Key, tuple[str, str]] = field(default_factory=dict)  # key -> (role, topic)


@dataclass
class _EpBuf:
    id: int
    begin: dict | None = None
    end: dict | None = None
    data: dict[int, list] = field(default_factory=dict)


class _Assembler:
    """Messages -> episodes: every instant of every channel an episode writes, or the intact pieces."""

    def __init__(self, path: Path, channels: dict[int, ChannelInfo], wanted: set[int] | None,
                 count_only: bool, time_filtered: bool, strict: bool) -> None:
        self.path, self.channels, self.wanted = path, channels, wanted
        self.count_only, self.time_filtered, self.strict = count_only, time_filtered, strict
        self.open: dict[int, _EpBuf] = {}
        self.ep_meta: dict[int, dict[str, str]] = {}
        self.unknown_warned: set[int] = set()
        self.orphans = 0
        self.dropped: list[tuple[int, int, int]] = []  # (episode, steps kept, steps seen) of incomplete episodes

    def message(self, msg: Message, offset: int | None) -> list[EpisodeData]:
        ch = self.channels.get(msg.channel_id)
        at = "" if offset is None else f" at byte {offset}"
        if ch is None:
            self.orphans += 1
            return []
        if ch.role == "episode":
            try:
                ev = decode_episode(msg.data)
            except DecodeError as err:
                raise RecordingError(f"undecodable episode marker: {err}", path=self.path, channel=ch.topic,
                                     offset=offset) from err
            buf = self.open.setdefault(ev["episode"], _EpBuf(ev["episode"]))
            if ev["event"] == "begin":
                buf.begin = ev
                return []
            buf.end = ev
            return self.finalize(self.open.pop(ev["episode"]))
        if not ch.known:
            if ch.id not in self.unknown_warned and (self.wanted is None or ch.id in self.wanted):
                self.unknown_warned.add(ch.id)
                if self.strict:
                    raise UnknownSchemaError(f"not a tactrl tensor channel: {ch.why_unknown}", path=self.path,
                                             channel=ch.topic, offset=offset)
                warnings.warn(RecordingLossWarning(f"{self.path}: channel {ch.topic} skipped{at}: not a tactrl "
                                                   f"tensor channel ({ch.why_unknown})"), stacklevel=4)
            return []
        if self.wanted is not None and ch.id not in self.wanted:
            return []
        try:
            v = TensorView.FromString(msg.data)
        except DecodeError as err:
            raise ShapeMismatchError(f"undecodable message (log time {msg.log_time}): {err}", path=self.path,
                                     channel=ch.topic, offset=offset) from err
        if (v.shape != ch.shape_bytes or len(v.data) != ch.msg_nbytes or
                (v.sample >= ch.samples if ch.samples else v.sample)):
            raise ShapeMismatchError(
                f"message (log time {msg.log_time}) has shape {parse_shape(v.shape)}, {len(v.data)} data bytes, "
                f"sample {v.sample}; the channel's schema says shape {list(ch.msg_shape)}, {ch.msg_nbytes} bytes"
                + (f", {ch.samples} samples" if ch.samples else ""), path=self.path, channel=ch.topic, offset=offset)
        buf = self.open.get(v.episode) or self.open.setdefault(v.episode, _EpBuf(v.episode))
        buf.data.setdefault(ch.id, []).append((v.step, v.sample, None if self.count_only else v.data))
        return []

    def finish(self) -> list[EpisodeData]:
        out = [e for ep in sorted(self.open) for e in self.finalize(self.open[ep])]
        self.open.clear()
        return out

    def finalize(self, buf: _EpBuf) -> list[EpisodeData]:
        meta = self.ep_meta.get(buf.id, {})
        mode = (buf.begin or {}).get("mode") or (buf.end or {}).get("mode") or meta.get("mode")
        if not mode:
            mode = "transitions" if {self.channels[c].role for c in buf.data} & {"root", "next"} else "instants"
        if buf.begin is not None:
            by_topic = {c.topic: c.id for c in self.channels.values()}
            ids = [by_topic.get(t) for t in buf.begin["topics"]] if buf.begin["topics"] else buf.begin["channels"]
            expected = [c for c in ids if c in self.channels and self.channels[c].known
                        and (self.wanted is None or c in self.wanted)]
        else:
            expected = sorted(buf.data)
        expected_steps = int(buf.end["steps"]) if buf.end else (int(meta["steps"]) if "steps" in meta else None)
        reason = (buf.end or {}).get("reason") or meta.get("reason", "")
        traj_id = int((buf.begin or {}).get("traj_id", -1))
        if not expected:
            if expected_steps and not self.time_filtered:
                self._warn(buf, f"all {expected_steps} steps lost (no messages of its channels were readable)")
                self.dropped.append((buf.id, 0, expected_steps))
            return []
        tables, n_max = {}, 0
        for c in expected:  # per channel: message order, (step * samples + sample) keys, messages per step
            entries, n = buf.data.get(c, []), max(self.channels[c].samples, 1)
            keys = np.fromiter((e[0] * n + e[1] for e in entries), dtype=np.int64, count=len(entries))
            order = np.argsort(keys, kind="stable")
            keys = keys[order]
            uniq = np.ones(len(keys), dtype=bool)
            uniq[1:] = keys[1:] != keys[:-1]
            if not uniq.all():
                self._warn(buf, f"{int((~uniq).sum())} duplicate messages on {self.channels[c].topic} ignored")
            full = np.bincount(keys[uniq] // n)
            tables[c] = (order[uniq], keys[uniq], full, n)
            n_max = max(n_max, len(full))
        n_steps = max(n_max - 1, 0) if mode == "transitions" else n_max
        seen = n_steps
        n_steps = max(n_steps, expected_steps or 0)

        def has(c, lo, hi):  # steps lo..hi-1 fully present on channel c
            full, n = tables[c][2], tables[c][3]
            return np.concatenate([full, np.zeros(max(hi - len(full), 0), np.int64)])[lo:hi] == n

        ok = np.ones(n_steps, dtype=bool)
        for c in expected:
            role = self.channels[c].role
            if mode == "instants" or role == "root":
                ok &= has(c, 0, n_steps)
            elif role == "state":
                ok &= has(c, 0, n_steps) & has(c, 1, n_steps + 1)
            else:
                ok &= has(c, 1, n_steps + 1)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(np.int8), [0]])))
        runs = list(zip(edges[::2].tolist(), edges[1::2].tolist()))
        kept = sum(b - a for a, b in runs)
        complete = buf.end is not None and kept == n_steps and len(runs) <= 1
        if not self.time_filtered and not complete:
            unit = "transitions" if mode == "transitions" else "steps"
            self.dropped.append((buf.id, kept, n_steps if buf.end is not None else max(seen, kept)))
            self._warn(buf, f"no end marker (the recording was cut off): kept {kept} {unit} in {len(runs)} intact "
                            "piece(s)" if buf.end is None else
                       f"kept {kept} of {n_steps} {unit} in {len(runs)} intact piece(s); {n_steps - kept} lost")
        roles = {self.channels[c].key: (self.channels[c].role, self.channels[c].topic) for c in expected}
        return [EpisodeData(self.path, buf.id, piece, None if self.count_only else
                            self._build(buf, expected, tables, mode, a, b), b - a, complete, reason, traj_id, mode, roles)
                for piece, (a, b) in enumerate(runs)]

    def _warn(self, buf: _EpBuf, what: str) -> None:
        warnings.warn(RecordingLossWarning(f"{self.path}: episode {buf.id}: {what}"), stacklevel=5)

    def _values(self, buf, c, tables, lo: int, hi: int) -> torch.Tensor:
        ch = self.channels[c]
        order, keys, _, n = tables[c]
        p0 = int(np.searchsorted(keys, lo * n))
        raw = bytearray().join(buf.data[c][i][2] for i in order[p0:p0 + (hi - lo) * n])  # writable: tensors own it
        arr = np.frombuffer(raw, dtype=ch.wire)
        if ch.samples:
            arr = np.moveaxis(arr.reshape(hi - lo, ch.samples, *ch.msg_shape), 1, 1 + ch.axis)
        return from_wire(np.ascontiguousarray(arr.reshape(hi - lo, *ch.shape)), ch.dtype)

    def _build(self, buf, expected, tables, mode: str, a: int, b: int) -> TensorDict:
        td = TensorDict({}, batch_size=[b - a])
        for c in expected:
            ch = self.channels[c]
            if mode == "instants" or ch.role == "root":
                td.set(ch.key, self._values(buf, c, tables, a, b))
            elif ch.role == "state":
                v = self._values(buf, c, tables, a, b + 1)
                td.set(ch.key, v[:-1])
                td.set(("next", *ch.key), v[1:].clone())
            else:
                td.set(("next", *ch.key), self._values(buf, c, tables, a + 1, b + 1))
        return td


def _topic_of(t: str | Iterable[str]) -> str:
    return (t if t.startswith("/") else "/" + t) if isinstance(t, str) else "/" + "/".join(t)


def iter_episodes(paths: str | Path | Iterable[str | Path], *, topics: Iterable[str | Iterable[str]] | None = None,
                  start_s: float | None = None, end_s: float | None = None, strict: bool = False,
                  validate_crcs: bool = True, count_only: bool = False,
                  report: ScanReport | None = None) -> Iterator[EpisodeData]:
    """Stream the episodes of one recording, a folder of them or a list, file by file.

    Args:
        topics: keep only these channels (``"/tactile/markers"``, ``"tactile/markers"`` or a key tuple;
            ``/next/...`` for next-only keys). A topic the file lacks raises :class:`MissingChannelError`.
        start_s, end_s: keep messages with ``start_s <= log_time < end_s`` (seconds on the recording's
            timeline, as a viewer shows it); chunks outside are skipped unread.
        strict: raise on any damage instead of warning and returning the intact part.
        count_only: lengths only (``td`` is ``None``): a cheap pass to size a buffer.
        report: filled with what was read and lost (single file).

    Episodes come out when their end marker is read, so memory holds only the episodes still open.
    Damage (a cut-off file, a bad chunk, lost steps) gives :class:`RecordingLossWarning` naming it.
    """
    window = tuple(None if s is None else int(round(s * 1e9)) for s in (start_s, end_s))
    want = None if topics is None else {_topic_of(t) for t in topics}
    for path in recording_files(paths):
        yield from _iter_file(path, want, window, strict, validate_crcs, count_only,
                              report if report is not None else ScanReport(path))


def _iter_file(path: Path, want, window, strict, validate_crcs, count_only, report: ScanReport):
    summary, report.summary_error = check_summary(path)
    if report.summary_error and strict:
        raise RecordingError(report.summary_error, path=path)
    yielded: set[tuple[int, int]] = set()
    if summary is not None and summary.chunk_indexes:
        channels = {c.id: ChannelInfo.build(c, summary.schemas.get(c.schema_id)) for c in summary.channels.values()}
        wanted = None if want is None else _resolve(path, channels, want, final=True)
        asm = _Assembler(path, channels, wanted, count_only, window != (None, None), strict)
        try:
            with open(path, "rb") as f:
                reader = make_reader(f, validate_crcs=validate_crcs)
                asm.ep_meta = {int(m.metadata["episode"]): dict(m.metadata) for m in reader.iter_metadata()
                               if m.name == EPISODE_METADATA and m.metadata.get("episode", "").isdigit()}
                names = None if wanted is None else [channels[c].topic for c in wanted] + [EPISODE_TOPIC]
                for _, _, msg in reader.iter_messages(names, starting_at=window[0], ending_before=window[1], log_time_order=False):
                    for ep in asm.message(msg, None):
                        yielded.add((ep.episode, ep.piece))
                        yield ep
                for ep in asm.finish():
                    yield ep
            report.complete, report.size, report.end_offset = True, path.stat().st_size, path.stat().st_size
            report.messages = sum(summary.statistics.channel_message_counts.values()) if summary.statistics else 0
            report.chunks, report.dropped = len(summary.chunk_indexes), asm.dropped
            return
        except Exception:  # a bad chunk (or a message to report with its byte offset): the scan below says which
            pass
    yield from (ep for ep in _scan_episodes(path, want, window, strict, validate_crcs, count_only, report, summary)
                if (ep.episode, ep.piece) not in yielded)


def _scan_episodes(path: Path, want, window, strict, validate_crcs, count_only, report: ScanReport, summary):
    """Episodes from :func:`scan`; channels come from a summary that passed its CRC where there is one (a
    damaged chunk may hold their definitions), else from the data section."""
    schemas: dict[int, Schema] = dict(summary.schemas) if summary is not None else {}
    channels = {c.id: ChannelInfo.build(c, schemas.get(c.schema_id)) for c in summary.channels.values()} \
        if summary is not None else {}
    wanted = None if want is None else _resolve(path, channels, want, final=False)
    asm = _Assembler(path, channels, wanted, count_only, window != (None, None), strict)
    for item in scan(path, report, validate_crcs=validate_crcs, start_ns=window[0], end_ns=window[1], strict=strict):
        kind, rec = item[0], item[1]
        if kind == "message":
            if ((window[0] is not None and rec.log_time < window[0]) or
                    (window[1] is not None and rec.log_time >= window[1])):
                if channels.get(rec.channel_id) is None or channels[rec.channel_id].role != "episode":
                    continue
            yield from asm.message(rec, item[2])
        elif kind == "schema":
            schemas[rec.id] = rec
        elif kind == "channel" and rec.id not in channels:
            channels[rec.id] = ChannelInfo.build(rec, schemas.get(rec.schema_id))
            if want is not None:
                wanted |= _resolve(path, channels, want, final=False)
        elif kind == "metadata" and rec.name == EPISODE_METADATA and rec.metadata.get("episode", "").isdigit():
            asm.ep_meta[int(rec.metadata["episode"])] = dict(rec.metadata)
    for msg in report.loss_messages():
        warnings.warn(RecordingLossWarning(msg), stacklevel=3)
    if asm.orphans:
        warnings.warn(RecordingLossWarning(f"{path}: {asm.orphans} messages skipped: their channel definition "
                                           "was in a lost chunk"), stacklevel=3)
    if want is not None:
        _resolve(path, channels, want, final=True)
    yield from asm.finish()
    report.dropped = asm.dropped


def _resolve(path, channels: dict[int, ChannelInfo], want: set[str], final: bool) -> set[int]:
    """Ids of the wanted topics; at the end (``final``) a topic the recording lacks raises."""
    for c in channels.values():
        if c.topic in want and not c.known:
            raise UnknownSchemaError(f"requested topic is not a tactrl tensor channel: {c.why_unknown}",
                                     path=path, channel=c.topic)
    missing = want - {c.topic for c in channels.values()}
    if final and missing:
        have = sorted(c.topic for c in channels.values() if c.known and c.role != "episode")
        raise MissingChannelError(f"no channel {sorted(missing)} in the recording (it has {have})",
                                  path=path, channel=sorted(missing)[0])
    return {c.id for c in channels.values() if c.topic in want}


@dataclass
class RecordingMeta:
    """What a recording says about itself: ``info`` (tactrl version, git revision, ...), the resolved
    ``config``, other metadata records by name, attachments by name, and per-episode end records."""

    path: Path
    info: dict[str, str]
    config: dict[str, Any] | None
    metadata: dict[str, dict[str, str]]
    attachments: dict[str, bytes]
    episodes: list[dict[str, str]]
    complete: bool


def read_meta(path: str | Path) -> RecordingMeta:
    """Metadata and attachments of a recording (mcap's index where the file is finished; else a scan)."""
    path = Path(path)
    summary, _ = check_summary(path)
    if summary is not None:
        with open(path, "rb") as f:
            reader = make_reader(f)
            records, attached, complete = list(reader.iter_metadata()), list(reader.iter_attachments()), True
    else:
        report = ScanReport(path)
        items = list(scan(path, report, decode_chunks=False))
        records = [i[1] for i in items if i[0] == "metadata"]
        attached, complete = [i[1] for i in items if i[0] == "attachment"], report.complete
    metadata = {m.name: dict(m.metadata) for m in records if m.name != EPISODE_METADATA}
    config = None
    if "tactrl.config" in metadata:
        try:
            config = json.loads(metadata["tactrl.config"]["json"])
        except (KeyError, json.JSONDecodeError) as err:
            raise RecordingError(f"metadata tactrl.config is not JSON: {err}", path=path) from err
    return RecordingMeta(path, metadata.get("tactrl", {}), config, metadata, {a.name: a.data for a in attached},
                         [dict(m.metadata) for m in records if m.name == EPISODE_METADATA], complete)
