"""Protobuf schemas of tactrl recordings: built with ``descriptor_pb2``, coded by protobuf's own classes.

Every tensor message is a proto3 message ``tactrl.<Kind>Tensor``::

    uint64 episode = 1;  uint64 step = 2;  uint32 sample = 3;  // sample: index within a multi-rate step
    repeated uint32 shape = 4;                                  // packed
    repeated <T> data = 5;                                      // packed (``bytes`` for uint8)

The schema data is a serialized ``FileDescriptorSet`` (MCAP's ``protobuf`` schema encoding), so Foxglove
and any protobuf decoder read the messages without tactrl. Episode markers are ``tactrl.Episode``.

The one hand-made piece is the tensor fast path: a packed fixed-width field is a tag, a length and the
raw little-endian values, i.e. byte-for-byte a ``bytes`` field with the same number. So tensors travel
through a wire-compatible twin message ``TensorView`` (``bytes shape = 4; bytes data = 5``): the writer
puts ``ndarray`` bytes in unchanged, the reader gets them back for one ``np.frombuffer``. Setting a
``repeated float`` from numpy instead converts every element to a Python float (~13 µs for a 260-D
field against < 1 µs), and at 100k messages/s that would be most of the recorder's time.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np
import torch
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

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


_KINDS = {
    "float": WireKind("tactrl.FloatTensor", _F.TYPE_FLOAT, np.dtype("<f4")),
    "double": WireKind("tactrl.DoubleTensor", _F.TYPE_DOUBLE, np.dtype("<f8")),
    "int32": WireKind("tactrl.Int32Tensor", _F.TYPE_SFIXED32, np.dtype("<i4")),
    "uint32": WireKind("tactrl.UInt32Tensor", _F.TYPE_FIXED32, np.dtype("<u4")),
    "int64": WireKind("tactrl.Int64Tensor", _F.TYPE_SFIXED64, np.dtype("<i8")),
    "uint64": WireKind("tactrl.UInt64Tensor", _F.TYPE_FIXED64, np.dtype("<u8")),
    "bool": WireKind("tactrl.BoolTensor", _F.TYPE_BOOL, np.dtype("u1")),  # packed varints 0/1: one byte each
    "bytes": WireKind("tactrl.BytesTensor", _F.TYPE_BYTES, np.dtype("u1")),
}
# torch dtype name -> wire kind (narrow types widen losslessly; the reader narrows back exactly)
_DTYPE_KIND = {
    "float32": "float", "float16": "float", "bfloat16": "float", "float64": "double",
    "int8": "int32", "int16": "int32", "int32": "int32", "uint16": "uint32", "uint32": "uint32",
    "int64": "int64", "uint64": "uint64", "bool": "bool", "uint8": "bytes",
}
_SCHEMA_KIND = {k.schema: k for k in _KINDS.values()}
_U64, _U32, _S64, _STR, _BYTES = _F.TYPE_UINT64, _F.TYPE_UINT32, _F.TYPE_SINT64, _F.TYPE_STRING, _F.TYPE_BYTES
_EPISODE_FIELDS = [  # (name, type, repeated)
    ("episode", _U64, False), ("event", _STR, False),      # "begin" | "end"
    ("stream", _U64, False),                              # batch row the episode was written from
    ("base_ns", _S64, False),                             # log_time = base_ns + round(t * 1e9)
    ("steps", _U64, False),                               # end: transitions (or instants) written
    ("channels", _U32, True),                             # begin: channel ids (files written before topics)
    ("mode", _STR, False), ("reason", _STR, False),       # transitions | instants; done | break | closed | ...
    ("traj_id", _S64, False),                             # ("collector","traj_ids") at the first step, or -1
    ("topics", _STR, True),                               # begin: topics the episode writes
]


def _message(fp, name: str, fields) -> None:
    m = fp.message_type.add(name=name)
    for number, (fname, ftype, repeated) in enumerate(fields, start=1):
        f = m.field.add(name=fname, number=number, type=ftype, json_name=fname,
                        label=_F.LABEL_REPEATED if repeated else _F.LABEL_OPTIONAL)
        if repeated and ftype not in (_STR, _BYTES):
            f.options.packed = True


def _file(name: str, view: bool) -> descriptor_pb2.FileDescriptorProto:
    fp = descriptor_pb2.FileDescriptorProto(name=name, package="tactrl", syntax="proto3")
    head = [("episode", _U64, False), ("step", _U64, False), ("sample", _U32, False)]
    if view:
        _message(fp, "TensorView", head + [("shape", _BYTES, False), ("data", _BYTES, False)])
        return fp
    for kind in _KINDS.values():
        data = ("data", kind.proto_type, kind.proto_type != _BYTES)
        _message(fp, kind.schema.split(".")[-1], head + [("shape", _U32, True), data])
    _message(fp, "Episode", _EPISODE_FIELDS)
    return fp


_FILE = _file("tactrl/record.proto", view=False)
SCHEMA_DATA = descriptor_pb2.FileDescriptorSet(file=[_FILE]).SerializeToString()  # every schema's data
_POOL = descriptor_pool.DescriptorPool()
_POOL.Add(_FILE)
_POOL.Add(_file("tactrl/record_view.proto", view=True))
Episode = message_factory.GetMessageClass(_POOL.FindMessageTypeByName(EPISODE_SCHEMA))
TensorView = message_factory.GetMessageClass(_POOL.FindMessageTypeByName("tactrl.TensorView"))
_Shape = message_factory.GetMessageClass(_POOL.FindMessageTypeByName("tactrl.FloatTensor"))


def encode_episode(**fields) -> bytes:
    return Episode(**fields).SerializeToString()


def decode_episode(buf: bytes) -> dict:
    m = Episode.FromString(buf)
    return {name: list(getattr(m, name)) if repeated else getattr(m, name) for name, _, repeated in _EPISODE_FIELDS}


def shape_bytes(shape: tuple[int, ...]) -> bytes:
    """The packed payload of ``shape`` as it appears in a tensor message (what ``TensorView.shape`` holds)."""
    return TensorView.FromString(_Shape(shape=list(shape)).SerializeToString()).shape


def parse_shape(payload: bytes) -> list[int]:
    return list(_Shape.FromString(TensorView(shape=payload).SerializeToString()).shape)


def tensor_head(shape: tuple[int, ...], nbytes: int) -> bytes:
    """Constant bytes of a tensor message after episode/step/sample: the shape field and the data header."""
    full = TensorView(shape=shape_bytes(shape), data=bytes(nbytes)).SerializeToString()
    return full[:len(full) - nbytes]


def step_prefix(episode: int, step: int) -> bytes:
    return TensorView(episode=episode, step=step).SerializeToString()


def sample_field(sample: int) -> bytes:
    return TensorView(sample=sample).SerializeToString()


def wire_kind(dtype: torch.dtype | str) -> WireKind:
    name = dtype if isinstance(dtype, str) else str(dtype).removeprefix("torch.")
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
    t, wire = t.detach().cpu().contiguous(), wire_kind(t.dtype).wire
    if t.dtype == torch.float16:  # numpy's half -> float keeps NaN payloads (torch's may not)
        return t.numpy().astype("<f4")
    if t.dtype == torch.bfloat16:  # bfloat16 is the top half of a float32: shift the bits
        return (t.view(torch.int16).numpy().astype(np.int32) << 16).view("<f4")
    if t.dtype == torch.bool:
        return t.numpy().view(np.uint8)
    if t.dtype in (torch.int8, torch.int16, torch.uint16):
        t = t.to(torch.int64)
    return np.ascontiguousarray(t.numpy().astype(wire, copy=False))


def from_wire(arr: np.ndarray, dtype: torch.dtype) -> torch.Tensor:
    """Inverse of :func:`to_wire` (bit-exact)."""
    if dtype == torch.bool:
        return torch.from_numpy(arr != 0)
    if dtype == torch.float16:
        return torch.from_numpy(arr.astype(np.float16))
    if dtype == torch.bfloat16:
        return torch.from_numpy((np.ascontiguousarray(arr).view(np.int32) >> 16).astype(np.int16)).view(torch.bfloat16)
    if dtype == torch.uint16:
        return torch.from_numpy(arr.astype(np.int64)).to(torch.uint16)
    t = torch.from_numpy(arr)
    return t if t.dtype == dtype else t.to(dtype)


def key_topic(key: tuple[str, ...], role: str) -> str:
    return ("/next/" if role == "next" else "/") + "/".join(key)


def channel_metadata(key: tuple[str, ...], role: str, dtype: torch.dtype, shape: tuple[int, ...],
                     sample_axis: int | None = None, rate_hz: float | None = None) -> dict[str, str]:
    meta = {"tactrl.key": json.dumps(list(key)), "tactrl.role": role,
            "tactrl.dtype": str(dtype).removeprefix("torch."), "tactrl.shape": json.dumps(list(shape))}
    if sample_axis is not None:
        meta["tactrl.sample_axis"] = str(sample_axis)
        meta["tactrl.rate_hz"] = repr(float(rate_hz))
    return meta
