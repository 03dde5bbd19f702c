"""Protobuf schemas of tactrl recordings: built with ``descriptor_pb2``, coded by protobuf's own classes.

Every tensor message is a proto3 message ``tactrl.<Kind>Tensor``::

    uint64 episode = 1;  uint64 step = 2;  uint32 sample = 3;  // sample: index within a multi-rate step
    repeated uint32 shape = 4;                                  // packed
    repeated <T> data = 5;                                      // packed (``bytes`` for uint8)

The schema data is a serialized ``FileDescriptorSet`` (MCAP's ``protobuf`` schema encoding), so Foxglove
and any protobuf decoder read the messages without tactrl. Episode markers are ``tactrl.Episode``.

The one hand-made piece is the tensor fast path: a packed fixed-width field is a tag, a length and the raw
little-endian values, byte-for-byte a ``bytes`` field with the same number; so tensors travel through the
wire-compatible twin ``TensorView`` (``bytes shape = 4; bytes data = 5``), ``ndarray`` bytes in unchanged and
out for one ``np.frombuffer``. Setting a ``repeated float`` from numpy converts every element to a Python float
(~13 µs for a 260-D field against < 1 µs): at 100k messages/s, most of the recorder's time.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import torch
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.message import DecodeError

ENCODING, EPISODE_SCHEMA, EPISODE_TOPIC, EPISODE_METADATA = "protobuf", "tactrl.Episode", "/tactrl/episode", "tactrl.episode"
_F = descriptor_pb2.FieldDescriptorProto
_U64, _U32, _S64, _STR, _BYTES = _F.TYPE_UINT64, _F.TYPE_UINT32, _F.TYPE_SINT64, _F.TYPE_STRING, _F.TYPE_BYTES
# schema tactrl.<Kind>Tensor -> (protobuf element type, numpy wire dtype)
_KINDS = {"Float": (_F.TYPE_FLOAT, "<f4"), "Double": (_F.TYPE_DOUBLE, "<f8"), "Int32": (_F.TYPE_SFIXED32, "<i4"),
          "UInt32": (_F.TYPE_FIXED32, "<u4"), "Int64": (_F.TYPE_SFIXED64, "<i8"), "UInt64": (_F.TYPE_FIXED64, "<u8"),
          "Bool": (_F.TYPE_BOOL, "u1"),  # packed varints 0/1: one byte each
          "Bytes": (_BYTES, "u1")}
# torch dtype -> kind (narrow types widen losslessly; the reader narrows back exactly)
_DTYPE_KIND = {"float32": "Float", "float16": "Float", "bfloat16": "Float", "float64": "Double", "int8": "Int32",
               "int16": "Int32", "int32": "Int32", "uint16": "UInt32", "uint32": "UInt32", "int64": "Int64",
               "uint64": "UInt64", "bool": "Bool", "uint8": "Bytes"}
_HEAD = [("episode", _U64), ("step", _U64), ("sample", _U32)]
_EPISODE = [("episode", _U64), ("event", _STR),       # "begin" | "end"
            ("stream", _U64),                         # batch row the episode was written from
            ("base_ns", _S64),                        # log_time = base_ns + round(t * 1e9)
            ("steps", _U64),                          # end: transitions (or instants) written
            ("channels", _U32, True),                 # begin: channel ids (files written before topics)
            ("mode", _STR), ("reason", _STR),         # transitions | instants; done | break | closed | ...
            ("traj_id", _S64),                        # ("collector","traj_ids") at the first step, or -1
            ("topics", _STR, True)]                   # begin: topics the episode writes


def _file(name: str, messages: dict[str, list]) -> descriptor_pb2.FileDescriptorProto:
    fp = descriptor_pb2.FileDescriptorProto(name=name, package="tactrl", syntax="proto3")
    for message, fields in messages.items():
        m = fp.message_type.add(name=message)
        for number, (fname, ftype, *repeated) in enumerate(fields, start=1):
            f = m.field.add(name=fname, number=number, type=ftype, json_name=fname,
                            label=_F.LABEL_REPEATED if repeated else _F.LABEL_OPTIONAL)
            if repeated and ftype not in (_STR, _BYTES):
                f.options.packed = True
    return fp


_FILE = _file("tactrl/record.proto", {f"{kind}Tensor": _HEAD + [("shape", _U32, True), ("data", t, *[True] * (t != _BYTES))]
                                      for kind, (t, _) in _KINDS.items()} | {"Episode": _EPISODE})
SCHEMA_DATA = descriptor_pb2.FileDescriptorSet(file=[_FILE]).SerializeToString()  # every schema's data
_POOL = descriptor_pool.DescriptorPool()
_POOL.Add(_FILE)
_POOL.Add(_file("tactrl/record_view.proto", {"TensorView": _HEAD + [("shape", _BYTES), ("data", _BYTES)]}))
Episode, TensorView, _Float = (message_factory.GetMessageClass(_POOL.FindMessageTypeByName(f"tactrl.{n}"))
                               for n in ("Episode", "TensorView", "FloatTensor"))


def shape_bytes(shape: tuple[int, ...]) -> bytes:
    """The packed payload of ``shape`` as it appears in a tensor message (what ``TensorView.shape`` holds)."""
    return TensorView.FromString(_Float(shape=list(shape)).SerializeToString()).shape


def parse_shape(payload: bytes) -> list[int] | str:
    """The shape a ``TensorView.shape`` payload holds (its bytes' hex where they are not a packed shape)."""
    try:
        return list(_Float.FromString(TensorView(shape=payload).SerializeToString()).shape)
    except DecodeError:
        return f"<undecodable {payload[:16].hex()}>"


def tensor_head(shape: tuple[int, ...], nbytes: int) -> bytes:
    """Constant bytes of a tensor message after episode/step/sample: the shape field and the data header."""
    full = TensorView(shape=shape_bytes(shape), data=bytes(nbytes)).SerializeToString()
    return full[:len(full) - nbytes]


def wire_schema(dtype: torch.dtype) -> tuple[str, np.dtype]:
    """(schema name, numpy wire dtype) of a torch dtype; ``TypeError`` for one that cannot be recorded."""
    kind = _DTYPE_KIND.get(str(dtype).removeprefix("torch."))
    if kind is None:
        raise TypeError(f"dtype {dtype} cannot be recorded (supported: {sorted(_DTYPE_KIND)})")
    return f"tactrl.{kind}Tensor", np.dtype(_KINDS[kind][1])


def schema_wire(name: str) -> np.dtype | None:
    """Numpy wire dtype of a tactrl tensor schema (None: not one)."""
    kind = _KINDS.get(name.removeprefix("tactrl.").removesuffix("Tensor")) if name.startswith("tactrl.") else None
    return None if kind is None else np.dtype(kind[1])


def torch_dtype(name: str) -> torch.dtype:
    if name not in _DTYPE_KIND:
        raise TypeError(f"unknown dtype {name!r}")
    return getattr(torch, name)


def to_wire(t: torch.Tensor) -> np.ndarray:
    """A contiguous little-endian numpy array in the wire dtype of ``t`` (same shape). Narrow types widen
    through numpy (its half -> float keeps NaN payloads; torch's may not)."""
    t, wire = t.detach().cpu().contiguous(), wire_schema(t.dtype)[1]
    if t.dtype == torch.bfloat16:  # bfloat16 is the top half of a float32: shift the bits
        return (t.view(torch.int16).numpy().astype(np.int32) << 16).view("<f4")
    if t.dtype == torch.bool:
        return t.numpy().view(np.uint8)
    return np.ascontiguousarray(t.numpy().astype(wire, copy=False))


def from_wire(arr: np.ndarray, dtype: torch.dtype) -> torch.Tensor:
    """Inverse of :func:`to_wire` (bit-exact)."""
    if dtype == torch.bool:
        return torch.from_numpy(arr != 0)
    if dtype == torch.bfloat16:
        return torch.from_numpy((np.ascontiguousarray(arr).view(np.int32) >> 16).astype(np.int16)).view(torch.bfloat16)
    return torch.from_numpy(arr.astype(str(dtype).removeprefix("torch."), copy=False))  # numpy names torch's dtypes


def as_key(key: str | Iterable[str]) -> tuple[str, ...]:
    """``"tactile/markers"``, ``"/tactile/markers"`` or ``("tactile","markers")`` -> ``("tactile","markers")``."""
    return tuple(p for p in key.split("/") if p) if isinstance(key, str) else tuple(key)


def as_topic(key: str | Iterable[str]) -> str:
    """Any form :func:`as_key` takes -> the channel topic ``"/tactile/markers"``."""
    return "/" + "/".join(as_key(key))
