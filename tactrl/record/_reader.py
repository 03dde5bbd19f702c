"""Reading recordings back: one walk over mcap's ``StreamReader`` that keeps every intact chunk.

mcap's seeking reader (``make_reader``) raises at the first chunk whose CRC fails, cannot read a file without
a footer, and checks no summary CRC; so :func:`scan` walks the file with mcap's ``StreamReader`` (chunks
whole) and decodes each chunk with mcap's ``breakup_chunk`` itself, only to skip a bad chunk (with a warning)
and to stop at a cut keeping every record before it; chunks outside a time window stay undecompressed. On an
8 MB cable recording (50k messages) the walk takes 0.6 s, ``make_reader(...).iter_messages`` 1.4 s. A summary
whose CRC checks out gives the channels up front; ``read_meta`` reads a finished file through mcap's index.
"""

from __future__ import annotations

import json
import os
import struct
import warnings
import zlib
from array import array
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
    ENCODING, EPISODE_METADATA, EPISODE_SCHEMA, Episode, TensorView, as_topic, from_wire, parse_shape,
    schema_wire, shape_bytes, torch_dtype,
)

Key = tuple[str, ...]
_MAGIC = b"\x89MCAP0\r\n"
_READ_ERRORS = (McapError, struct.error, ValueError, EOFError, UnicodeDecodeError, MemoryError, OverflowError)


def recording_files(paths: str | Path | Iterable[str | Path]) -> list[Path]:
    """A file, a folder (its ``*.mcap``, recursively, sorted) or a list of either -> files."""
    out: list[Path] = []
    for p in map(Path, [paths] if isinstance(paths, (str, Path)) else paths):
        if not p.exists():
            raise RecordingError("no such recording", path=p)
        if not (found := sorted(p.rglob("*.mcap")) if p.is_dir() else [p]):
            raise RecordingError("folder holds no .mcap recordings", path=p)
        out += found
    return out


@dataclass
class ChannelInfo:
    """A channel record (and its schema) as tactrl understands it (``known=False``: not a tactrl tensor channel,
    ``why_unknown`` says why)."""

    channel: Channel
    schema: Schema | None
    known: bool = False
    role: str = ""
    key: Key = ()
    dtype: torch.dtype | None = None
    shape: tuple[int, ...] = ()      # per step
    samples: int = 0                 # multi-rate: messages per step (``shape[axis]``), else 0
    axis: int | None = None
    wire: np.dtype | None = None
    msg_shape: tuple[int, ...] = ()
    msg_nbytes: int = 0
    shape_bytes: bytes = b""
    why_unknown: str = ""

    def __post_init__(self) -> None:
        self.id, self.topic, schema, meta = self.channel.id, self.channel.topic, self.schema, self.channel.metadata
        if schema is not None and schema.name == EPISODE_SCHEMA:
            self.known, self.role = True, "episode"
            return
        wire = schema_wire(schema.name) if schema else None
        if wire is None or self.channel.message_encoding != ENCODING or schema.encoding != ENCODING:
            self.why_unknown = ((f"schema {schema.name!r} ({schema.encoding})" if schema else "no schema")
                                + f", message encoding {self.channel.message_encoding!r}")
            return
        try:
            self.key, self.role = tuple(json.loads(meta["tactrl.key"])), meta["tactrl.role"]
            self.dtype = torch_dtype(meta["tactrl.dtype"])
            self.shape = self.msg_shape = tuple(int(s) for s in json.loads(meta["tactrl.shape"]))
            if "tactrl.sample_axis" in meta:
                self.axis = int(meta["tactrl.sample_axis"])
                self.samples = self.shape[self.axis]
                self.msg_shape = self.shape[:self.axis] + self.shape[self.axis + 1:]
        except (KeyError, ValueError, TypeError, IndexError) as err:
            self.why_unknown = f"schema {schema.name} without valid tactrl channel metadata ({err})"
            return
        if self.role not in ("state", "root", "next"):
            self.why_unknown = f"unknown role {self.role!r}"
            return
        self.wire, self.shape_bytes, self.known = wire, shape_bytes(self.msg_shape), True
        self.msg_nbytes = int(np.prod(self.msg_shape, dtype=np.int64)) * wire.itemsize


@dataclass
class ScanReport:
    """What a read found: whether the file was finished, where reading stopped, what was lost, the data
    section's schemas, metadata and attachments, and the channels (``iter_episodes`` adds those of a summary
    whose CRC checks out; ``log_times`` per channel: ask with ``{}``)."""

    path: Path
    size: int = 0
    complete: bool = False           # footer and closing magic read
    end_offset: int = 0              # end of the last record read whole
    error: str | None = None         # why reading stopped early
    chunks: int = 0
    messages: int = 0
    bad_chunks: list[str] = field(default_factory=list)  # what was skipped, where, and why
    summary_error: str | None = None  # the summary section failed its CRC: the data section was read instead
    dropped: list[tuple[int, int, int]] = field(default_factory=list)  # (episode, steps kept, steps seen)
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, ChannelInfo] = field(default_factory=dict)
    metadata: list[Metadata] = field(default_factory=list)
    attachments: list[Attachment] = field(default_factory=list)
    episodes: dict[str, set[int]] = field(default_factory=lambda: {"begin": set(), "end": set()})
    log_times: dict[int, array] | None = None
    message_bytes: int = 0           # with ``log_times``: message records' bytes, as in a chunk before compression

    @property
    def lost_bytes(self) -> int:
        return 0 if self.complete else self.size - self.end_offset

    @property
    def status(self) -> str:
        return "complete" if self.complete and not self.bad_chunks and not self.summary_error else "recoverable"

    def loss_messages(self) -> list[str]:
        out = [] if self.complete else [
            f"{self.path}: recording not finished ({self.error}); read {self.messages} messages in {self.chunks} "
            f"chunks up to byte {self.end_offset} of {self.size}; " + (
                f"the {self.lost_bytes} bytes after it (at most the chunk open when the writer stopped) are lost"
                if self.lost_bytes else "it ends on a record boundary: what the writer had not flushed (at most the "
                "chunk open when it stopped) never reached the file")]
        if self.summary_error:
            out.append(f"{self.path}: {self.summary_error}; read the data section instead of the summary")
        return out + [f"{self.path}: {b}" for b in self.bad_chunks]


def check_summary(path: Path) -> tuple[Any, str | None]:
    """``(summary, None)`` of a finished file whose summary CRC matches (``summary`` None if it has none);
    ``(None, why)`` where the summary's CRC does not match or the footer is unreadable."""
    try:
        with open(path, "rb") as f:
            size = os.fstat(f.fileno()).st_size
            f.seek(max(size - 37, 0))
            tail = f.read(37)
            if size < 2 * len(_MAGIC) + 29 or tail[-8:] != _MAGIC or tail[0] != 0x02:
                return None, None
            start, _, crc = struct.unpack_from("<QQI", tail, 9)
            if start == 0:
                return None, None
            f.seek(start)
            if crc and (got := zlib.crc32(f.read(size - 12 - start))) != crc:
                return None, (f"summary section CRC mismatch (footer says {crc:#010x}, bytes {start}..{size} "
                              f"give {got:#010x})")
            f.seek(0)
            return make_reader(f).get_summary(), None
    except (*_READ_ERRORS, OSError) as err:
        return None, f"unreadable summary section ({err})"


def summary_channels(path: Path, report: ScanReport) -> bool:
    """Put the channels of a summary whose CRC checks out into ``report`` (a damaged chunk may hold their
    definitions) and say whether there were any; a mismatch goes to ``report.summary_error``."""
    summary, report.summary_error = check_summary(path)
    if summary is not None:
        report.channels |= {c.id: ChannelInfo(c, summary.schemas.get(c.schema_id)) for c in summary.channels.values()}
    return summary is not None


def scan(path: str | Path, report: ScanReport, *, validate_crcs: bool = True,
         start_ns: int | None = None, end_ns: int | None = None, strict: bool = False,
         decode_chunks: bool = True) -> Iterator[tuple[Message, int]]:
    """``(message, offset)`` in file order (``offset``: of its record, or of the chunk holding it); the data
    section's schemas, channels, metadata and attachments go to ``report``. A cut ends the scan and a bad
    chunk is skipped, both noted in ``report``; ``strict`` raises."""
    path = Path(path)
    with open(path, "rb") as f:
        report.size = os.fstat(f.fileno()).st_size
        head = f.read(len(_MAGIC))
        if head != _MAGIC:
            if _MAGIC.startswith(head):  # the file ends inside the magic
                raise TruncatedRecordingError(f"file ends after {len(head)} bytes, before the MCAP header",
                                              path=path, offset=len(head))
            raise RecordingError("not an MCAP file (bad magic)", path=path, offset=0)
        records = StreamReader(f, skip_magic=True, emit_chunks=True, record_size_limit=1 << 30).records
        pos, in_summary = len(_MAGIC), False
        report.end_offset = pos  # the magic is whole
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
            report.end_offset, inner = pos, [rec]
            if isinstance(rec, Chunk):
                if ((start_ns is not None and rec.message_end_time < start_ns) or not decode_chunks
                        or (end_ns is not None and rec.message_start_time >= end_ns)):
                    continue
                try:  # here, not in mcap's readers: they raise at a bad chunk instead of skipping it
                    inner = breakup_chunk(rec, validate_crc=validate_crcs)
                    report.chunks += 1
                except Exception as err:  # CRCValidationError, a zstd/lz4 error, a malformed record inside
                    why = err or type(err).__name__
                    if strict:
                        raise CorruptChunkError(f"chunk skipped: {why}", path=path, offset=start) from err
                    report.bad_chunks.append(f"chunk at byte {start} ({len(rec.data)} bytes, log time "
                                             f"{rec.message_start_time / 1e9:.6f}..{rec.message_end_time / 1e9:.6f} s) "
                                             f"skipped: {why}")
                    continue
            in_summary |= isinstance(rec, DataEnd)  # the summary's copies of schemas and channels are not read
            report.complete |= isinstance(rec, Footer)
            for r in inner:
                if isinstance(r, Message) and not in_summary:  # a summary record damaged into a message opcode
                    report.messages += 1
                    yield r, start
                elif isinstance(r, Schema) and not in_summary:
                    report.schemas.setdefault(r.id, r)  # and a channel read before its schema (against the spec):
                    report.channels |= {cid: ChannelInfo(c.channel, r) for cid, c in report.channels.items()
                                        if c.schema is None and c.channel.schema_id == r.id}
                elif isinstance(r, Channel) and not in_summary and r.id not in report.channels:
                    report.channels[r.id] = ChannelInfo(r, report.schemas.get(r.schema_id))
                elif isinstance(r, (Metadata, Attachment)):
                    (report.metadata if isinstance(r, Metadata) else report.attachments).append(r)
        if not report.complete and report.error is None:
            report.error = f"the file ends after byte {pos} without a footer"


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


class _Assembler:
    """Messages -> episodes: every instant of every channel an episode writes, or the intact pieces.
    ``open[episode]``: ``[begin, end, {channel: {step * samples + sample: data}}, duplicates]``."""

    def __init__(self, path: Path, report: ScanReport, want: set[str] | None, window, count_only: bool,
                 strict: bool) -> None:
        self.path, self.report, self.want, self.window = path, report, want, window
        self.count_only, self.strict, self.time_filtered = count_only, strict, window != (None, None)
        self.info = report.channels.get
        self.open: dict[int, list] = {}
        self.warned, self.orphans = set(), 0  # unknown channels warned of; messages of no known channel

    def wanted(self, ch: ChannelInfo) -> bool:
        return self.want is None or ch.topic in self.want

    def check_topics(self) -> None:
        """A requested topic the recording lacks, or one that is not a tactrl tensor channel, raises."""
        channels, want = self.report.channels.values(), self.want or set()
        if bad := [c for c in channels if c.topic in want and not c.known]:
            raise UnknownSchemaError(f"requested topic is not a tactrl tensor channel: {bad[0].why_unknown}",
                                     path=self.path, channel=bad[0].topic)
        if missing := sorted(want - {c.topic for c in channels}):
            have = sorted(c.topic for c in channels if c.known and c.role != "episode")
            raise MissingChannelError(f"no channel {missing} in the recording (it has {have})", path=self.path,
                                      channel=missing[0])

    def message(self, msg: Message, offset: int) -> list[EpisodeData]:
        ch = self.info(msg.channel_id)
        if ch is None:
            self.orphans += 1
            return []
        if ch.role == "episode":
            try:
                ev = Episode.FromString(msg.data)
            except DecodeError as err:
                raise RecordingError(f"undecodable episode marker: {err}", path=self.path, channel=ch.topic,
                                     offset=offset) from err
            self.report.episodes.setdefault(ev.event, set()).add(ev.episode)
            self.open.setdefault(ev.episode, [None, None, {}, 0])[ev.event == "end"] = ev
            return self.finalize(ev.episode) if ev.event == "end" else []
        lo, hi = self.window
        if (lo is not None and msg.log_time < lo) or (hi is not None and msg.log_time >= hi) or not self.wanted(ch):
            return []
        if not ch.known:
            if ch.id not in self.warned:
                self.warned.add(ch.id)
                if self.strict or self.want is not None:
                    raise UnknownSchemaError(f"not a tactrl tensor channel: {ch.why_unknown}", path=self.path,
                                             channel=ch.topic, offset=offset)
                warnings.warn(RecordingLossWarning(f"{self.path}: channel {ch.topic} skipped at byte {offset}: not "
                                                   f"a tactrl tensor channel ({ch.why_unknown})"), stacklevel=4)
            return []
        try:
            v = TensorView.FromString(msg.data)
        except DecodeError as err:
            raise ShapeMismatchError(f"undecodable message (log time {msg.log_time}): {err}", path=self.path,
                                     channel=ch.topic, offset=offset) from err
        if v.shape != ch.shape_bytes or len(v.data) != ch.msg_nbytes or v.sample >= max(ch.samples, 1):
            raise ShapeMismatchError(
                f"message (log time {msg.log_time}) has shape {parse_shape(v.shape)}, {len(v.data)} data bytes, "
                f"sample {v.sample}; the channel's schema says shape {list(ch.msg_shape)}, {ch.msg_nbytes} bytes"
                + (f", {ch.samples} samples" if ch.samples else ""), path=self.path, channel=ch.topic, offset=offset)
        ep = self.open.setdefault(v.episode, [None, None, {}, 0])
        d, k = ep[2].setdefault(ch.id, {}), v.step * max(ch.samples, 1) + v.sample
        ep[3] += k in d
        d.setdefault(k, None if self.count_only else v.data)
        return []

    def finalize(self, episode: int) -> list[EpisodeData]:
        begin, end, data, dups = self.open.pop(episode)
        meta = {} if end is not None else next((m.metadata for m in self.report.metadata if m.name == EPISODE_METADATA
                                                and m.metadata.get("episode") == str(episode)), {})
        chans = {c: self.info(c) for c in sorted(data)}
        mode = (begin.mode if begin else "") or (end.mode if end else "") or meta.get("mode") or \
            ("transitions" if {c.role for c in chans.values()} & {"root", "next"} else "instants")
        if begin is not None:
            by_topic = {c.topic: c.id for c in self.report.channels.values()}
            ids = [by_topic.get(t) for t in begin.topics] if begin.topics else list(begin.channels)
            chans = {c: ch for c in ids if (ch := self.info(c)) is not None and ch.known and self.wanted(ch)}
        want_steps = end.steps if end is not None else (int(meta["steps"]) if "steps" in meta else None)
        if dups:
            self._warn(episode, f"{dups} duplicate messages ignored")
        if not chans:
            if want_steps and not self.time_filtered:
                self._warn(episode, f"all {want_steps} steps lost (no messages of its channels were readable)")
                self.report.dropped.append((episode, 0, want_steps))
            return []
        full = {c: np.bincount(np.fromiter(data.get(c, ()), np.int64) // max(ch.samples, 1)) == max(ch.samples, 1)
                for c, ch in chans.items()}  # per channel and step: every sample of it is here
        seen = max(max(map(len, full.values())) - (mode == "transitions"), 0)
        n = max(seen, want_steps or 0)
        ok = np.ones(n, dtype=bool)
        for c, ch in chans.items():  # step k needs instant k of root and state channels, k + 1 of state and next
            for lo in [0] if mode == "instants" else {"root": [0], "state": [0, 1], "next": [1]}[ch.role]:
                ok &= np.concatenate([full[c], np.zeros(max(lo + n - len(full[c]), 0), bool)])[lo:lo + n]
        runs = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(np.int8), [0]]))).reshape(-1, 2).tolist()
        kept = int(ok.sum())
        complete = end is not None and kept == n
        if not self.time_filtered and not complete:
            unit = "transitions" if mode == "transitions" else "steps"
            self.report.dropped.append((episode, kept, n if end is not None else max(seen, kept)))
            self._warn(episode, f"no end marker (the recording was cut off): kept {kept} {unit} in {len(runs)} intact "
                                "piece(s)" if end is None else
                       f"kept {kept} of {n} {unit} in {len(runs)} intact piece(s); {n - kept} lost")
        return [EpisodeData(self.path, episode, piece, None if self.count_only else self._build(data, chans, mode, a, b),
                            b - a, complete, (end.reason if end else "") or meta.get("reason", ""),
                            begin.traj_id if begin else -1, mode, {ch.key: (ch.role, ch.topic) for ch in chans.values()})
                for piece, (a, b) in enumerate(runs)]

    def _warn(self, episode: int, what: str) -> None:
        warnings.warn(RecordingLossWarning(f"{self.path}: episode {episode}: {what}"), stacklevel=5)

    def _build(self, data, chans: dict[int, ChannelInfo], mode: str, a: int, b: int) -> TensorDict:
        def values(c: int, ch: ChannelInfo, lo: int, hi: int) -> torch.Tensor:
            n = max(ch.samples, 1)
            arr = np.frombuffer(bytearray().join(data[c][k] for k in range(lo * n, hi * n)), dtype=ch.wire)  # writable
            if ch.samples:
                arr = np.moveaxis(arr.reshape(hi - lo, n, *ch.msg_shape), 1, 1 + ch.axis)
            return from_wire(np.ascontiguousarray(arr.reshape(hi - lo, *ch.shape)), ch.dtype)

        td = TensorDict({}, batch_size=[b - a])
        for c, ch in chans.items():
            if mode == "instants" or ch.role == "root":
                td.set(ch.key, values(c, ch, a, b))
            elif ch.role == "state":
                v = values(c, ch, a, b + 1)
                td.set(ch.key, v[:-1])
                td.set(("next", *ch.key), v[1:].clone())
            else:
                td.set(("next", *ch.key), values(c, ch, a + 1, b + 1))
        return td


def iter_episodes(paths: str | Path | Iterable[str | Path], *, topics: Iterable[str | Iterable[str]] | None = None,
                  start_s: float | None = None, end_s: float | None = None, strict: bool = False,
                  validate_crcs: bool = True, count_only: bool = False,
                  report: ScanReport | None = None) -> Iterator[EpisodeData]:
    """Stream the episodes of one recording, a folder of them or a list, file by file.

    Args:
        topics: keep only these channels (``"/tactile/markers"``, ``"tactile/markers"`` or a key tuple;
            ``/next/...`` for next-only keys). A topic the file lacks raises :class:`MissingChannelError`.
        start_s, end_s: keep messages with ``start_s <= log_time < end_s`` (seconds on the recording's
            timeline, as a viewer shows it); chunks outside are skipped undecompressed.
        strict: raise on any damage instead of warning and returning the intact part.
        count_only: lengths only (``td`` is ``None``): a cheap pass to size a buffer.
        report: filled with what was read and lost (single file).

    Episodes come out when their end marker is read, so memory holds only the episodes still open.
    Damage (a cut-off file, a bad chunk, lost steps) gives :class:`RecordingLossWarning` naming it.
    """
    window = tuple(None if s is None else int(round(s * 1e9)) for s in (start_s, end_s))
    want = None if topics is None else {as_topic(t) for t in topics}
    for path in recording_files(paths):
        rep = report if report is not None else ScanReport(path)
        summarized = summary_channels(path, rep)
        if rep.summary_error and strict:
            raise RecordingError(rep.summary_error, path=path)
        asm = _Assembler(path, rep, want, window, count_only, strict)
        if summarized:
            asm.check_topics()
        for msg, offset in scan(path, rep, validate_crcs=validate_crcs, start_ns=window[0], end_ns=window[1],
                                strict=strict):
            if rep.log_times is not None:
                rep.log_times.setdefault(msg.channel_id, array("q")).append(msg.log_time)
                rep.message_bytes += len(msg.data) + 31  # opcode, length and 22 bytes of fixed fields
            yield from asm.message(msg, offset)
        for line in rep.loss_messages():
            warnings.warn(RecordingLossWarning(line), stacklevel=2)
        if asm.orphans:
            warnings.warn(RecordingLossWarning(f"{path}: {asm.orphans} messages skipped: their channel definition "
                                               "was in a lost chunk"), stacklevel=2)
        asm.check_topics()
        yield from (e for ep in sorted(asm.open) for e in asm.finalize(ep))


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
    report = ScanReport(path, complete=check_summary(path)[0] is not None)
    if report.complete:
        with open(path, "rb") as f:
            reader = make_reader(f)
            report.metadata, report.attachments = [*reader.iter_metadata()], [*reader.iter_attachments()]
    else:
        for _ in scan(path, report, decode_chunks=False):
            pass
    metadata = {m.name: dict(m.metadata) for m in report.metadata if m.name != EPISODE_METADATA}
    try:
        config = json.loads(metadata["tactrl.config"]["json"]) if "tactrl.config" in metadata else None
    except (KeyError, json.JSONDecodeError) as err:
        raise RecordingError(f"metadata tactrl.config is not JSON: {err}", path=path) from err
    return RecordingMeta(path, metadata.get("tactrl", {}), config, metadata, {a.name: a.data for a in report.attachments},
                         [dict(m.metadata) for m in report.metadata if m.name == EPISODE_METADATA], report.complete)
