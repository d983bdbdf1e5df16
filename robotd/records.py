"""``record``: :func:`dataclasses.dataclass`, with three of its methods made without compiling.

Python 3.11's ``dataclass`` writes the source of six methods for a frozen class (``__init__``,
``__repr__``, ``__eq__``, ``__hash__``, ``__setattr__``, ``__delattr__``) and compiles each with
``exec``: ~0.8 ms a class here, 10-15x that on the robot's core.  robotd defines ~70 of them
before it can say READY=1, so that was ~45 ms of a ~260 ms start (``python -X importtime``;
``robotd bench --only ready`` measures the start).  ``record`` takes the same arguments and
makes the same class, except that ``__repr__``, ``__eq__`` and ``__hash__`` are closures over
the class's fields (their values read with one :func:`operator.attrgetter`, as fast as the
compiled ones): the same behaviour, at about 60 % of the cost.  ``dataclasses.fields``,
``replace``, ``asdict`` and type checkers see an ordinary dataclass (mypy is shown
``dataclasses.dataclass`` itself).

Python 3.13's ``dataclass`` compiles one function a class; with it, this module can go.
"""

from __future__ import annotations

import dataclasses
import operator
import reprlib
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, TypeVar

__all__ = ["record"]

_Values = Callable[[Any], tuple[Any, ...]]
_F = TypeVar("_F", bound=Callable[..., Any])


def _values_of(names: list[str]) -> _Values:
    """A function returning the tuple of these attributes of an object."""
    if not names:
        return lambda obj: ()
    if len(names) == 1:
        (name,) = names
        return lambda obj: (getattr(obj, name),)
    return operator.attrgetter(*names)


def _named(function: _F, cls: type, name: str) -> _F:
    function.__name__ = name
    function.__qualname__ = f"{cls.__qualname__}.{name}"
    return function


def _repr_fn(cls: type, names: list[str]) -> Callable[[Any], str]:
    values = _values_of(names)

    @reprlib.recursive_repr()  # as dataclasses' own: a record holding itself prints "..."
    def repr_(self: Any) -> str:
        items = ", ".join(f"{n}={v!r}" for n, v in zip(names, values(self), strict=True))
        return f"{self.__class__.__qualname__}({items})"

    return _named(repr_, cls, "__repr__")


def _eq_fn(cls: type, names: list[str]) -> Callable[[Any, object], Any]:
    values = _values_of(names)

    def eq(self: Any, other: object) -> Any:
        if other.__class__ is self.__class__:
            return values(self) == values(other)
        return NotImplemented

    return _named(eq, cls, "__eq__")


def _hash_fn(cls: type, names: list[str]) -> Callable[[Any], int]:
    values = _values_of(names)

    def hash_(self: Any) -> int:
        return hash(values(self))

    return _named(hash_, cls, "__hash__")


_LIGHT_FROZEN = "__record_frozen__"  # in the class of a record frozen by the closures below


def _frozen_setattr_fn(cls: type, names: frozenset[str]) -> Callable[[Any, str, Any], None]:
    def setattr_(self: Any, name: str, value: Any) -> None:
        if name in names and name not in self.__dict__:
            object.__setattr__(self, name, value)  # __init__'s: the field's first value
        elif type(self) is cls or name in names:
            # dataclasses' frozen rule, and message
            raise dataclasses.FrozenInstanceError(f"cannot assign to field {name!r}")
        else:
            object.__setattr__(self, name, value)  # a subclass's own attribute

    return _named(setattr_, cls, "__setattr__")


def _frozen_delattr_fn(cls: type, names: frozenset[str]) -> Callable[[Any, str], None]:
    def delattr_(self: Any, name: str) -> None:
        if type(self) is cls or name in names:
            raise dataclasses.FrozenInstanceError(f"cannot delete field {name!r}")
        object.__delattr__(self, name)

    return _named(delattr_, cls, "__delattr__")


def _has_explicit_hash(cls: type) -> bool:
    # dataclasses' rule: a __hash__ in the class body counts, unless it is the None that Python
    # puts there for a class that defines __eq__.
    if "__hash__" not in cls.__dict__:
        return False
    return not (cls.__dict__["__hash__"] is None and "__eq__" in cls.__dict__)


def _process(cls: type, params: dict[str, Any]) -> type:
    want_repr = params.pop("repr", True)
    want_eq = params.pop("eq", True)
    if params.get("order") or params.get("unsafe_hash"):
        # Not used in robotd: leave those to dataclasses, which compiles them.
        return dataclasses.dataclass(cls, repr=want_repr, eq=want_eq, **params)
    explicit_hash = _has_explicit_hash(cls)
    own_repr, own_eq = "__repr__" in cls.__dict__, "__eq__" in cls.__dict__
    frozen = params.get("frozen", False)
    # Frozen without slots: the guard is a closure too (below), and dataclasses is asked for a
    # mutable class, whose __init__ assigns through it.  Not with slots (the records built in
    # the tick: their __init__ stays at C speed) nor under a base frozen the compiled way
    # (dataclasses refuses to mix the two).
    light = frozen and not params.get("slots", False) and all(
        _LIGHT_FROZEN in base.__dict__ or not dataclasses.is_dataclass(base)
        for base in cls.__mro__[1:])
    if light:
        params["frozen"] = False
    new_cls: type = dataclasses.dataclass(cls, repr=False, eq=False, **params)
    fields = dataclasses.fields(new_cls)
    methods: dict[str, Any] = {}
    if light:
        names = frozenset(f.name for f in fields)
        methods["__setattr__"] = _frozen_setattr_fn(new_cls, names)
        methods["__delattr__"] = _frozen_delattr_fn(new_cls, names)
        methods[_LIGHT_FROZEN] = True
    if want_repr and not own_repr:
        methods["__repr__"] = _repr_fn(new_cls, [f.name for f in fields if f.repr])
    if want_eq:
        if not own_eq:
            methods["__eq__"] = _eq_fn(new_cls, [f.name for f in fields if f.compare])
        if not explicit_hash:
            if frozen:
                hashed = [f.name for f in fields if (f.compare if f.hash is None else f.hash)]
                methods["__hash__"] = _hash_fn(new_cls, hashed)
            else:
                methods["__hash__"] = None  # mutable and eq: unhashable, as dataclasses does
    for name, method in methods.items():
        setattr(new_cls, name, method)
    return new_cls


def _record(cls: type | None = None, /, **params: Any) -> Any:
    """``dataclasses.dataclass(cls, **params)``, the same class, made faster (module doc)."""
    if cls is None:
        return lambda c: _process(c, dict(params))
    return _process(cls, params)


if TYPE_CHECKING:
    from dataclasses import dataclass as record
else:
    record = _record
