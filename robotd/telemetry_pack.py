"""The telemetry encoder: msgpack's own C packer, or a faster pure-Python one where it is absent.

Debian's msgpack may run as its pure-Python fallback, which spends ~50-90 us per telemetry
message here (~1 ms on the robot's VIA C3): most of the telemetry budget of a tick.  Its
generic ``_pack`` tests every value against a chain of types and writes each through a
``BytesIO``; telemetry payloads are small maps of the same few types whose keys repeat in
every message.  :func:`pack_fast` dispatches on the exact type, caches the encodings of
short strings (keys, state and pattern names) and joins the parts once, which makes it 2-7x
faster than the fallback.  Its output is byte for byte what ``msgpack.packb(obj,
use_bin_type=True)`` writes (the tests compare them), so readers never know.

:func:`make_packer` picks: the C packer when msgpack has it (4-20x faster than either),
:func:`pack_fast` otherwise.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Any, cast

import msgpack

_FIXSTR = [bytes([0xA0 | n]) for n in range(32)]
_FIXMAP = [bytes([0x80 | n]) for n in range(16)]
_FIXARRAY = [bytes([0x90 | n]) for n in range(16)]
_INTS = {n: bytes([n]) for n in range(128)} | {n: struct.pack(">b", n) for n in range(-32, 0)}
_FLOAT = struct.Struct(">Bd").pack
_B_H = struct.Struct(">BH").pack
_B_I = struct.Struct(">BI").pack
_STR_CACHE_MAX = 4096  # distinct short strings remembered (keys and names: a few hundred)
_STR_CACHE_CHARS = 32  # longer strings are messages, not names: never cached
_MAX_DEPTH = 64  # deeper is a cycle or a bug, not telemetry

Packer = Callable[[Any], bytes]


def _int(value: int) -> bytes:
    if value >= 0:
        if value <= 0xFF:
            return b"\xcc" + bytes([value])
        if value <= 0xFFFF:
            return _B_H(0xCD, value)
        if value <= 0xFFFFFFFF:
            return _B_I(0xCE, value)
        if value <= 0xFFFFFFFFFFFFFFFF:
            return struct.pack(">BQ", 0xCF, value)
    else:
        if value >= -0x80:
            return struct.pack(">Bb", 0xD0, value)
        if value >= -0x8000:
            return struct.pack(">Bh", 0xD1, value)
        if value >= -0x80000000:
            return struct.pack(">Bi", 0xD2, value)
        if value >= -0x8000000000000000:
            return struct.pack(">Bq", 0xD3, value)
    raise OverflowError(f"integer {value} does not fit msgpack's 64 bits")


def _str(text: str) -> bytes:
    data = text.encode("utf-8")
    size = len(data)
    if size < 32:
        return _FIXSTR[size] + data
    if size <= 0xFF:
        return b"\xd9" + bytes([size]) + data
    if size <= 0xFFFF:
        return _B_H(0xDA, size) + data
    return _B_I(0xDB, size) + data


def _bin(data: bytes) -> bytes:
    size = len(data)
    if size <= 0xFF:
        return b"\xc4" + bytes([size]) + data
    if size <= 0xFFFF:
        return _B_H(0xC5, size) + data
    return _B_I(0xC6, size) + data


def _container(size: int, fix: list[bytes], code16: int) -> bytes:
    if size < 16:
        return fix[size]
    if size <= 0xFFFF:
        return _B_H(code16, size)
    return _B_I(code16 + 1, size)


class _FastPacker:
    """The pure-Python encoder; ``default`` turns other objects into plain data."""

    def __init__(self, default: Callable[[Any], Any] | None) -> None:
        self._default = default
        self._strings: dict[str, bytes] = {}

    def pack(self, obj: Any) -> bytes:
        parts: list[bytes] = []
        self._encode(obj, parts.append, 0)
        return b"".join(parts)

    def _encode(self, obj: Any, out: Callable[[bytes], None], depth: int) -> None:
        kind = type(obj)
        if kind is str:
            encoded = self._strings.get(obj)
            if encoded is None:
                encoded = _str(obj)
                if len(obj) <= _STR_CACHE_CHARS and len(self._strings) < _STR_CACHE_MAX:
                    self._strings[obj] = encoded
            out(encoded)
        elif kind is float:
            out(_FLOAT(0xCB, obj))
        elif kind is int:
            small = _INTS.get(obj)
            out(small if small is not None else _int(obj))
        elif kind is dict:
            if depth >= _MAX_DEPTH:
                raise ValueError("telemetry nested too deep")
            out(_container(len(obj), _FIXMAP, 0xDE))
            for key, value in obj.items():
                self._encode(key, out, depth + 1)
                self._encode(value, out, depth + 1)
        elif kind is list or kind is tuple:
            if depth >= _MAX_DEPTH:
                raise ValueError("telemetry nested too deep")
            out(_container(len(obj), _FIXARRAY, 0xDC))
            for value in obj:
                self._encode(value, out, depth + 1)
        elif obj is None:
            out(b"\xc0")
        elif obj is True:
            out(b"\xc3")
        elif obj is False:
            out(b"\xc2")
        elif kind is bytes:
            out(_bin(obj))
        else:
            self._encode(self._plain(obj), out, depth + 1)

    def _plain(self, obj: Any) -> Any:
        """A subclass of a plain type as that type (as msgpack does), else ``default``."""
        if isinstance(obj, bool):
            return bool(obj)
        if isinstance(obj, int):
            return int(obj)
        if isinstance(obj, float):
            return float(obj)
        if isinstance(obj, str):
            return str(obj)
        if isinstance(obj, bytes | bytearray | memoryview):
            return bytes(obj)
        if isinstance(obj, dict):
            return dict(obj)
        if isinstance(obj, list | tuple):
            return list(obj)
        if self._default is not None:
            plain = self._default(obj)
            if type(plain) is not type(obj):
                return plain
        raise TypeError(f"can not serialize {type(obj).__name__!r} object")


def c_msgpack() -> bool:
    """Whether msgpack has its C extension here."""
    return not msgpack.Packer.__module__.endswith("fallback")


def make_packer(default: Callable[[Any], Any] | None = None, *,
                prefer_c: bool = True) -> Packer:
    """A ``pack(obj) -> bytes`` function writing msgpack as ``use_bin_type=True`` does."""
    if prefer_c and c_msgpack():
        packer = msgpack.Packer(use_bin_type=True, default=default)
        return cast(Packer, packer.pack)
    return _FastPacker(default).pack


pack_fast = _FastPacker(None).pack
