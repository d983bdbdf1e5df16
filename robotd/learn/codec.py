"""States to plain msgpack-able data and back: tuples go out as lists and come back as tuples.

A state is an ``int``, a ``str``, or a tuple of states (nested to any depth).  ``bool`` is an
``int`` and survives as itself; numpy integers (a logical sensor's bin index, say) go out as
plain ``int``.  Anything else (floats, ``None``, lists, arrays) is refused when a table is
exported, because it would not come back equal to itself, and the table would silently split.
"""

from __future__ import annotations

import operator
from collections.abc import Hashable

from robotd.learn.errors import LearnError

State = Hashable
Plain = int | str | list["Plain"]

#: deeper nesting than this is a bug in the caller (or a cyclic structure), not a state
_MAX_DEPTH = 32


def encode_state(state: State, _depth: int = 0) -> Plain:
    """The plain form of ``state``: tuples become lists, numpy integers become ``int``."""
    if isinstance(state, str | int):
        return state
    if type(state) is tuple and all(type(part) is int or type(part) is str for part in state):
        return list(state)  # the common flat tuple of bins, ~3x faster (saves run on the tick)
    if isinstance(state, tuple):
        if _depth >= _MAX_DEPTH:
            raise LearnError(f"state nested deeper than {_MAX_DEPTH} levels")
        return [encode_state(part, _depth + 1) for part in state]
    if isinstance(state, float):
        raise LearnError(f"state {state!r} is a float: discretise it (an int bin) first")
    try:
        return operator.index(state)  # type: ignore[arg-type]  # numpy integers and the like
    except TypeError:
        raise LearnError(
            f"state {state!r} of type {type(state).__name__} cannot be stored: "
            "states are ints, strs or tuples of those"
        ) from None


def decode_state(plain: object, where: str = "", _depth: int = 0) -> State:
    """The state whose plain form is ``plain``: lists (and tuples) become tuples.

    ``where`` (``"ltm[12]"``) starts the error message: which section and row of a table.
    """
    if isinstance(plain, str | int):
        return plain
    at = f"{where}: " if where else ""
    if isinstance(plain, list | tuple):
        if _depth >= _MAX_DEPTH:
            raise LearnError(f"{at}stored state nested deeper than {_MAX_DEPTH} levels")
        return tuple(decode_state(part, where, _depth + 1) for part in plain)
    raise LearnError(
        f"{at}stored state {plain!r:.80} of type {type(plain).__name__} is not an int, str "
        "or list"
    )
