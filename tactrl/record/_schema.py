"""Protobuf schemas of tactrl recordings and the fast wire encoding of tensors.

Every tensor message is a proto3 message ``tactrl.<Kind>Tensor``::

    uint64 episode = 1;          // episode id within the file
    uint64 step = 2;             // instant index within the episode
    uint32 sample = 3;           // multi-rate channels: sample index within the step
    repeated uint32 shape = 4;   // shape of ``data`` (packed)
    repeated <T> data = 5;       // packed; ``bytes`` for uint8

Packed fixed-width fields (``float``, ``double``, ``[s]fixed32/64``) are a tag, a varint length and the
raw little-endian values, so a numpy array encodes with one ``tobytes`` and decodes with one
``frombuffer``. ``bool`` is a packed varint whose values 0/1 are single bytes. The schema data is a
serialized ``google.protobuf.FileDescriptorSet`` (MCAP's well-known ``protobuf`` schema encoding), so
Foxglove and other MCAP tooling decode the messages without tactrl.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import torch
from google.protobuf import descriptor_pb2

PROTO_FILE = "tactrl/record.proto"
PACKAGE = "tactrl"
ENCODING = "protobuf"
EPISODE_SCHEMA = "tactrl.Episode"
EPISODE_TOPIC = "/tactrl/episode"
EPISODE_METADATA = "tactrl.episode"

_F = descriptor_pb2.FieldDescriptorProto


@dataclass(frozen=True)
class WireKind:
    """How one torch dtype travels: protobuf element type, numpy wire dtype, schema name."""

    schema: str
    proto_type: int
    wire: np.dtype
    packed: bool = True  # False: a ``bytes`` field


_KINDS = {
    "float": WireKind("tactrl.FloatTensor", _F.TYPE_FLOAT, np.dtype("<f4")),
    "double": WireKind("tactrl.DoubleTensor", _F.TYPE_DOUBLE, np.dtype("<f8")),
    "int32": WireKind("tactrl.Int32Tensor", _F.TYPE_SFIXED32, np.dtype("<i4")),
    "uint32": WireKind("tactrl.UInt32Tensor", _F.TYPE_FIXED32, np.dtype("<u4")),
    "int64": WireKind("tactrl.Int64Tensor", _F.TYPE_SFIXED64, np.dtype("<i8")),
    "uint64": WireKind("tactrl.UInt64Tensor", _F.TYPE_FIXED64, np.dtype("<u8")),
    "bool": WireKind("tactrl.BoolTensor", _F.TYPE_BOOL, np.dtype("u1")),
    "bytes": WireKind("tactrl.BytesTensor", _F.TYPE_BYTES, np.dtype("u1"), packed=False),
}

# torch dtype name -> wire kind (narrow types widen losslessly; the reader narrows back exactly)
_DTYPE_KIND = {
    "float32": "float", "float16": "float", "bfloat16": "float", "float64": "double",
    "int8": "int32", "int16": "int32", "int32": "int32", "uint16": "uint32", "uint32": "uint32",
    "int64": "int64", "uint64": "uint64", "bool": "bool", "uint8": "bytes",
}
SCHEMA_NAMES = frozenset(k.schema for k in _KINDS.values())
_SCHEMA_KIND = {k.schema: k for k in _KINDS.values()}


def dtype_name(dtype: torch.dtype) -> str:
    return str(dtype).removeprefix("torch.")


def wire_kind(dtype: torch.dtype | str) -> WireKind:
    name = dtype if isinstance(dtype, str) else dtype_name(dtype)
    try:
        return _KINDS[_DTYPE_KIND[name]]
    except KeyError:
        raise TypeError(f"dtype {name} cannot be recorded (supported: {sorted(_DTYPE_KIND)})") from None


def kind_of_schema(name: str) -> WireKind | None:
    return _SCHEMA_KIND.get(name)


def torch_dtype(name: str) -> torch.dtype:
    dt = getattr(torch, name, None)
    if not isinstance(dt, torch.dtype) or name not in _DTYPE_KIND:
        raise TypeError(f"unknown dtype {name!r}")
    return dt


def to_wire(t: torch.Tensor) -> np.ndarray:
    """A contiguous little-endian numpy array in the wire dtype of ``t`` (same shape)."""
    t = t.detach()
    if t.device.type != "cpu":
        t = t.cpu()
    kind = wire_kind(t.dtype)
    if t.dtype == torch.float16:  # numpy's half <-> float conversions keep NaN payloads (torch's may not)
        return np.ascontiguousarray(t.contiguous().numpy().astype("<f4"))
    if t.dtype == torch.bfloat16:  # bfloat16 is the top half of a float32: shift the bits
        bits = t.contiguous().view(torch.int16).numpy().astype(np.int32) << 16
        return np.ascontiguousarray(bits).view("<f4")
    if t.dtype in (torch.int8, torch.int16):
        t = t.to(torch.int32)
    elif t.dtype == torch.uint16:
        t = t.to(torch.int64)  # numpy-safe route to uint32
        return np.ascontiguousarray(t.numpy().astype(np.uint32))
    elif t.dtype == torch.bool:
        return np.ascontiguousarray(t.numpy()).view(np.uint8)
    arr = np.ascontiguousarray(t.numpy())
    if arr.dtype != kind.wire:
        arr = arr.astype(kind.wire)
    return arr


def from_wire(arr: np.ndarray, dtype: torch.dtype) -> torch.Tensor:
    """Inverse of :func:`to_wire` (bit-exact)."""
    if dtype == torch.bool:
        return torch.from_numpy(arr != 0)
    if dtype == torch.uint16:
        return torch.from_numpy(arr.astype(np.int64)).to(torch.uint16)
    if dtype == torch.float16:
        return torch.from_numpy(arr.astype(np.float16))
    if dtype == torch.bfloat16:
        bits = (np.ascontiguousarray(arr).view(np.int32) >> 16).astype(np.int16)
        return torch.from_numpy(bits).view(torch.bfloat16)
    t = torch.from_numpy(arr)
    return t if t.dtype == dtype else t.to(dtype)


# ------------------------------------------------------------------ descriptors
def _tensor_message(fp: descriptor_pb2.FileDescriptorProto, kind: WireKind) -> None:
    m = fp.message_type.add()
    m.name = kind.schema.split(".")[-1]
    for number, name, ftype, label in (
        (1, "episode", _F.TYPE_UINT64, _F.LABEL_OPTIONAL),
        (2, "step", _F.TYPE_UINT64, _F.LABEL_OPTIONAL),
        (3, "sample", _F.TYPE_UINT32, _F.LABEL_OPTIONAL),
        (4, "shape", _F.TYPE_UINT32, _F.LABEL_REPEATED),
        (5, "data", kind.proto_type, _F.LABEL_OPTIONAL if not kind.packed else _F.LABEL_REPEATED),
    ):
        f = m.field.add()
        f.name, f.number, f.type, f.label, f.json_name = name, number, ftype, label, name
        if label == _F.LABEL_REPEATED:
            f.options.packed = True


EPISODE_FIELDS = (  # number, name, type, repeated
    (1, "episode", _F.TYPE_UINT64, False),
    (2, "event", _F.TYPE_STRING, False),     # "begin" | "end"
    (3, "stream", _F.TYPE_UINT64, False),    # batch row the episode was written from
    (4, "base_ns", _F.TYPE_SINT64, False),   # log_time = base_ns + round(t * 1e9)
    (5, "steps", _F.TYPE_UINT64, False),     # end: transitions (or instants) written
    (6, "channels", _F.TYPE_UINT32, True),   # begin: channel ids the episode writes
    (7, "mode", _F.TYPE_STRING, False),      # "transitions" | "instants"
    (8, "reason", _F.TYPE_STRING, False),    # end: done | break | closed | explicit | signal
    (9, "traj_id", _F.TYPE_SINT64, False),   # ("collector","traj_ids") at the first step, or -1
)


@lru_cache(maxsize=1)
def file_descriptor_set() -> bytes:
    """Serialized ``FileDescriptorSet`` with every tactrl message type (the data of each schema)."""
    fds = descriptor_pb2.FileDescriptorSet()
    fp = fds.file.add()
    fp.name, fp.package, fp.syntax = PROTO_FILE, PACKAGE, "proto3"
    for kind in _KINDS.values():
        _tensor_message(fp, kind)
    m = fp.message_type.add()
    m.name = EPISODE_SCHEMA.split(".")[-1]
    for number, name, ftype, repeated in EPISODE_FIELDS:
        f = m.field.add()
        f.name, f.number, f.type, f.json_name = name, number, ftype, name
        f.label = _F.LABEL_REPEATED if repeated else _F.LABEL_OPTIONAL
        if repeated:
            f.options.packed = True
    return fds.SerializeToString()


# ------------------------------------------------------------------ wire helpers
@lru_cache(maxsize=65536)
def varint(n: int) -> bytes:
    if n < 0:
        raise ValueError(f"varint of a negative number {n}")
    if n < 0x80:
        return bytes((n,))
    out = bytearray()
    while n >= 0x80:
        out.append((n & 0x7F) | 0x80)
        n >>= 7
    out.append(n)
    return bytes(out)


def zigzag(n: int) -> int:
    return (n << 1) ^ (n >> 63) if n < 0 else n << 1


def unzigzag(n: int) -> int:
    return (n >> 1) ^ -(n & 1)


def tensor_head(shape: tuple[int, ...], nbytes: int) -> bytes:
    """Constant part of a tensor message after episode/step/sample: the shape and the data header."""
    out = b""
    if shape:
        packed = b"".join(varint(int(s)) for s in shape)
        out += b"\x22" + varint(len(packed)) + packed
    return out + b"\x2a" + varint(nbytes)


def shape_field(shape: tuple[int, ...]) -> bytes:
    return b"".join(varint(int(s)) for s in shape)


def step_prefix(episode: int, step: int) -> bytes:
    return b"\x08" + varint(episode) + b"\x10" + varint(step)


def sample_field(sample: int) -> bytes:
    return b"\x18" + varint(sample)


def _read_varint(buf, i: int) -> tuple[int, int]:
    b = buf[i]
    if b < 0x80:
        return b, i + 1
    result, shift = 0, 0
    while True:
        b = buf[i]
        i += 1
        result |= (b & 0x7F) << shift
        if b < 0x80:
            return result, i
        shift += 7
        if shift > 70:
            raise ValueError("varint too long")


def parse_fields(buf: bytes | memoryview) -> dict[int, object]:
    """Generic proto wire parse: field number -> int (varint/fixed) or memoryview (length-delimited).

    A repeated length-delimited field keeps its last occurrence (tactrl writes each field once).
    Raises ``ValueError`` on malformed input.
    """
    mv = memoryview(buf)
    out: dict[int, object] = {}
    i, n = 0, len(mv)
    while i < n:
        tag, i = _read_varint(mv, i)
        field, wt = tag >> 3, tag & 7
        if wt == 0:
            out[field], i = _read_varint(mv, i)
        elif wt == 2:
            ln, i = _read_varint(mv, i)
            if i + ln > n:
                raise ValueError(f"field {field} runs past the end of the message ({i + ln} > {n})")
            out[field] = mv[i:i + ln]
            i += ln
        elif wt == 1:
            out[field] = int.from_bytes(mv[i:i + 8], "little")
            i += 8
        elif wt == 5:
            out[field] = int.from_bytes(mv[i:i + 4], "little")
            i += 4
        else:
            raise ValueError(f"unsupported wire type {wt} for field {field}")
    if i != n:
        raise ValueError("message ends mid-field")
    return out


def parse_packed_varints(mv: memoryview) -> tuple[int, ...]:
    vals, i = [], 0
    while i < len(mv):
        v, i = _read_varint(mv, i)
        vals.append(v)
    return tuple(vals)


def encode_episode(**fields) -> bytes:
    """Encode a ``tactrl.Episode`` message from keyword fields (names of :data:`EPISODE_FIELDS`)."""
    out = bytearray()
    for number, name, ftype, repeated in EPISODE_FIELDS:
        v = fields.get(name)
        if v is None:
            continue
        if repeated:
            packed = b"".join(varint(int(x)) for x in v)
            out += varint(number << 3 | 2) + varint(len(packed)) + packed
        elif ftype == _F.TYPE_STRING:
            raw = str(v).encode()
            out += varint(number << 3 | 2) + varint(len(raw)) + raw
        elif ftype == _F.TYPE_SINT64:
            out += varint(number << 3) + varint(zigzag(int(v)))
        else:
            out += varint(number << 3) + varint(int(v))
    return bytes(out)


def decode_episode(buf: bytes) -> dict[str, object]:
    f = parse_fields(buf)
    out: dict[str, object] = {}
    for number, name, ftype, repeated in EPISODE_FIELDS:
        if number not in f:
            out[name] = [] if repeated else ("" if ftype == _F.TYPE_STRING else 0)
            continue
        v = f[number]
        if repeated:
            out[name] = list(parse_packed_varints(v)) if isinstance(v, memoryview) else [v]
        elif ftype == _F.TYPE_STRING:
            out[name] = bytes(v).decode()
        elif ftype == _F.TYPE_SINT64:
            out[name] = unzigzag(int(v))
        else:
            out[name] = int(v)
    return out


def key_topic(key: tuple[str, ...], role: str) -> str:
    path = "/".join(key)
    return f"/next/{path}" if role == "next" else f"/{path}"


def channel_metadata(key: tuple[str, ...], role: str, dtype: torch.dtype, shape: tuple[int, ...],
                     sample_axis: int | None = None, rate_hz: float | None = None) -> dict[str, str]:
    meta = {"tactrl.key": json.dumps(list(key)), "tactrl.role": role, "tactrl.dtype": dtype_name(dtype),
            "tactrl.shape": json.dumps(list(shape))}
    if sample_axis is not None:
        meta["tactrl.sample_axis"] = str(sample_axis)
        meta["tactrl.rate_hz"] = repr(float(rate_hz))
    return meta
