"""The loopback protocol's messages: msgpack maps, numpy arrays as an extension type.

A request is ``{"op": str, ...}``; a reply ``{"ok": True, ...}`` or ``{"ok": False, "error": str}``. Arrays
travel as msgpack extension 1: ``dtype`` string, shape, raw C-order bytes (little-endian on every machine
tactrl runs on). Ops (see :mod:`tactrl.hardware._loopback`): ``hello``, ``begin_episode``, ``command``,
``state``, ``tactile``, ``move_to``, ``stop``, ``estop``, ``fault``, ``stats``, ``shutdown``.
"""

from __future__ import annotations

from typing import Any

import msgpack
import numpy as np

_ND = 1


def _default(obj: Any):
    if isinstance(obj, np.ndarray):
        arr = np.ascontiguousarray(obj)
        head = msgpack.packb([arr.dtype.str, list(arr.shape)])
        return msgpack.ExtType(_ND, head + arr.tobytes())
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"cannot send {type(obj).__name__} over the loopback protocol")


def _ext_hook(code: int, data: bytes):
    if code != _ND:
        return msgpack.ExtType(code, data)
    unpacker = msgpack.Unpacker()
    unpacker.feed(data)
    dtype, shape = next(unpacker)
    offset = unpacker.tell()
    return np.frombuffer(data, dtype=np.dtype(dtype), offset=offset).reshape(shape).copy()


def pack(message: dict[str, Any]) -> bytes:
    return msgpack.packb(message, default=_default, use_bin_type=True)


def unpack(payload: bytes) -> dict[str, Any]:
    out = msgpack.unpackb(payload, ext_hook=_ext_hook, raw=False, strict_map_key=False)
    if not isinstance(out, dict):
        raise ValueError(f"expected a msgpack map, got {type(out).__name__}")
    return out
