"""Plain data: the only values a tables file holds, and the helpers that handle them.

Plain data is what msgpack round-trips without extensions: ``None``, ``bool``, ``int``,
``float``, ``str``, ``bytes``, lists and maps with string keys.  Tuples are written as lists
(msgpack has no tuple), so a state such as ``(3, 7, "near")`` comes back as ``[3, 7, "near"]``;
:func:`freeze` turns it back into a hashable tuple for use as a dictionary key.
"""

from __future__ import annotations

from collections.abc import Hashable
from typing import Any

# States are small (the learners refuse deeper than 32 levels); a damaged file's need not be.
MAX_STATE_DEPTH = 32
# Any value: deeper nesting would make Python's own recursive == and repr fail on it.
MAX_DEPTH = 64


_EXACT_SCALARS = frozenset({type(None), bool, int, float, str, bytes})


def check_plain(value: Any, where: str, limit: int = MAX_DEPTH) -> None:
    """Raise ``ValueError`` naming ``where`` unless ``value`` is exactly plain data.

    Exactly: only the types msgpack decodes to (no tuples, subclasses or numpy values), maps
    with ``str`` keys, nested at most ``limit`` deep.  Iterative; it is used on the small
    parts of a file (the large Q and LTM lists have checks of their own).
    """
    stack: list[tuple[Any, int]] = [(value, 0)]
    while stack:
        item, depth = stack.pop()
        kind = type(item)
        if kind in _EXACT_SCALARS:
            continue
        if depth > limit:
            raise ValueError(f"{where}: nested deeper than {limit} levels")
        if kind is dict:
            if not all(type(key) is str for key in item):
                raise ValueError(f"{where}: a map key is not a string")
            stack.extend((child, depth + 1) for child in item.values())
        elif kind is list:
            stack.extend((child, depth + 1) for child in item)
        else:
            raise ValueError(f"{where}: a value of type {kind.__name__} is not plain data")


def key_path(prefix: str, key: object) -> str:
    """``prefix.key``, or ``prefix[<repr>]`` for a key that would break a one-line message."""
    if isinstance(key, str) and key.isprintable() and key and "." not in key and "[" not in key:
        return f"{prefix}.{key}" if prefix else key
    return f"{prefix}[{key!r}]"


def freeze(value: Any, _depth: int = 0) -> Hashable:
    """A hashable form of a plain state or key: lists become tuples, recursively.

    Raises ``TypeError`` for a map, or for nesting deeper than :data:`MAX_STATE_DEPTH`.
    """
    if isinstance(value, list | tuple):
        flat = tuple(value)
        try:
            hash(flat)  # the common case, a list of ints and strs: no recursion needed
        except TypeError:
            if _depth >= MAX_STATE_DEPTH:
                raise TypeError(f"a state nested deeper than {MAX_STATE_DEPTH} levels") from None
            return tuple(freeze(v, _depth + 1) for v in value)
        return flat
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
    try:
        text = repr(thaw(value) if isinstance(value, tuple) else value)
    except RecursionError:
        return "<a deeply nested value>"
    return text if len(text) <= limit else text[: limit - 3] + "..."
