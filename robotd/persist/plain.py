"""Plain data: the only values a tables file holds, and the helpers that handle them.

Plain data is what msgpack round-trips without extensions: ``None``, ``bool``, ``int``,
``float``, ``str``, ``bytes``, lists and maps with string keys.  Tuples are written as lists
(msgpack has no tuple), so a state such as ``(3, 7, "near")`` comes back as ``[3, 7, "near"]``;
:func:`freeze` turns it back into a hashable tuple for use as a dictionary key.
"""

from __future__ import annotations

from collections.abc import Hashable
from typing import Any

from robotd.persist.errors import CorruptTableError

# A malicious or damaged file could nest lists deeper than any table ever does; the walk is
# iterative, so this only bounds the work, not the Python stack.
MAX_DEPTH = 64

_SCALARS = (type(None), bool, int, float, str, bytes)


def check_plain(value: Any, where: str) -> None:
    """Raise :class:`CorruptTableError` unless ``value`` is plain data (see the module doc).

    ``where`` names the value in the message, e.g. ``"t.rbt: body"``; the first offending
    item is reported with its path (``body.tables.box.q[3]``).
    """
    stack: list[tuple[Any, str, int]] = [(value, "", 0)]
    while stack:
        item, path, depth = stack.pop()
        if isinstance(item, _SCALARS):
            continue
        if depth >= MAX_DEPTH:
            raise CorruptTableError(f"{where}{path}: nested deeper than {MAX_DEPTH} levels")
        if isinstance(item, list):
            stack.extend((v, f"{path}[{i}]", depth + 1) for i, v in enumerate(item))
        elif isinstance(item, dict):
            for key, v in item.items():
                if not isinstance(key, str):
                    raise CorruptTableError(f"{where}{path}: map key {key!r} is not a string")
                stack.append((v, key_path(path, key), depth + 1))
        else:
            raise CorruptTableError(
                f"{where}{path}: unexpected value of type {type(item).__name__}")


def key_path(prefix: str, key: object) -> str:
    """``prefix.key``, or ``prefix[<repr>]`` for a key that would break a one-line message."""
    if isinstance(key, str) and key.isprintable() and key and "." not in key and "[" not in key:
        return f"{prefix}.{key}" if prefix else key
    return f"{prefix}[{key!r}]"


def freeze(value: Any) -> Hashable:
    """A hashable form of a plain state or key: lists become tuples, recursively."""
    if isinstance(value, list | tuple):
        return tuple(freeze(v) for v in value)
    if isinstance(value, dict):
        raise TypeError("a map cannot be a state")
    if not isinstance(value, Hashable):  # pragma: no cover - plain data is hashable
        raise TypeError(f"{type(value).__name__} cannot be a state")
    return value


def thaw(value: Hashable) -> Any:
    """The plain form of a frozen value: tuples become lists, recursively."""
    if isinstance(value, tuple):
        return [thaw(v) for v in value]
    return value


def describe(value: Any, limit: int = 60) -> str:
    """``repr`` of a plain value, shortened to ``limit`` characters for one-line messages."""
    text = repr(thaw(value) if isinstance(value, tuple) else value)
    return text if len(text) <= limit else text[: limit - 3] + "..."
