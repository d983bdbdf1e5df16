"""``record``: :func:`dataclasses.dataclass`, making the same classes with less compiling.

Python 3.11's ``dataclass`` writes the source of six methods for a frozen class (``__init__``,
``__repr__``, ``__eq__``, ``__hash__``, ``__setattr__``, ``__delattr__``) and compiles each with
``exec``: ~0.8 ms a class here, 10-15x that on the robot's core.  robotd makes ~70 of them
before it can say READY=1: 42-56 ms of its start (``robotd bench --only ready`` measures the
start; docs/performance.md says how the rest was found).  ``record`` takes the same arguments
and makes the same class, except that

* ``__repr__``, ``__eq__`` and ``__hash__`` are closures over the class's fields, their values
  read with one :func:`operator.attrgetter` (as fast as the compiled ones);
* a record without slots (one built now and then: a config, a save's result) also gets its
  ``__init__`` (arguments bound by an :class:`inspect.Signature`, 4-7 us a call) and its
  frozen guard as closures: nothing is compiled.  A record with slots keeps dataclasses'
  compiled ``__init__`` (~1 us): slots are for the records built every tick.

``dataclasses.fields``, ``replace``, ``asdict``, pickling and type checkers see an ordinary
dataclass (mypy is shown ``dataclasses.dataclass`` itself).  tests/test_records.py checks the
behaviour side by side with ``dataclasses.dataclass``.  Python 3.13's ``dataclass`` compiles
one function a class; with it, this module can go.
"""

from __future__ import annotations

import abc
import copy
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
    function.__module__ = cls.__module__  # (pickle finds it as cls's own)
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


def _init_fn(cls: type, fields: tuple[dataclasses.Field[Any], ...]) -> Callable[..., None]:
    """The ``__init__`` dataclasses would write, its arguments bound by a signature.

    4-7 us a call instead of ~1 us (five fields, timeit): for the records built now and then
    (a config, a save's result), not in the tick.
    """
    import inspect  # dataclasses imported it already

    positional: list[inspect.Parameter] = []
    keyword: list[inspect.Parameter] = []
    for f in fields:
        if not f.init:
            continue
        if f.default is not dataclasses.MISSING:
            default: Any = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = _FACTORY
        else:
            default = inspect.Parameter.empty
        kind = inspect.Parameter.KEYWORD_ONLY if f.kw_only else (
            inspect.Parameter.POSITIONAL_OR_KEYWORD)
        (keyword if f.kw_only else positional).append(
            inspect.Parameter(f.name, kind, default=default, annotation=f.type))
    try:
        signature = inspect.Signature([*positional, *keyword], return_annotation=None)
    except ValueError:  # as dataclasses says it, when the class is made
        names = [p.name for p in positional]
        late = next(p.name for i, p in enumerate(positional) if p.default is p.empty
                    and any(q.default is not q.empty for q in positional[:i]))
        raise TypeError(f"non-default argument {late!r} follows default argument "
                        f"(in {cls.__qualname__}: {', '.join(names)})") from None
    # (name, init, default, factory) in field order: dataclasses' order of assignment
    specs = [(f.name, f.init, f.default, f.default_factory) for f in fields]
    post_init = getattr(cls, "__post_init__", None) is not None
    setter = object.__setattr__  # past a frozen record's guard, as dataclasses' frozen init
    missing = dataclasses.MISSING

    where = f"{cls.__qualname__}.__init__()"

    def init(self: Any, /, *args: Any, **kwargs: Any) -> None:
        try:
            given = signature.bind(*args, **kwargs).arguments
        except TypeError as exc:  # which class, as Python's own message says
            raise TypeError(f"{where}: {exc}") from None
        for name, in_init, default, factory in specs:
            if in_init and name in given:
                value = given[name]
            elif factory is not missing:
                value = factory()
            elif in_init:
                value = default
            else:
                continue  # init=False without a factory: the class attribute, as dataclasses
            setter(self, name, value)
        if post_init:
            self.__post_init__()

    # dataclasses' name for self when a field is called "self"
    self_name = "__dataclass_self__" if "self" in signature.parameters else "self"
    init.__signature__ = signature.replace(  # type: ignore[attr-defined]
        parameters=[inspect.Parameter(self_name, inspect.Parameter.POSITIONAL_ONLY),
                    *signature.parameters.values()])
    init.__annotations__ = {**{p.name: p.annotation for p in signature.parameters.values()},
                            "return": None}
    return _named(init, cls, "__init__")


class _Factory:
    def __repr__(self) -> str:
        return "<factory>"  # dataclasses' own mark for a default factory in a signature


_FACTORY = _Factory()


def _frozen_setattr_fn(cls: type, names: frozenset[str]) -> Callable[[Any, str, Any], None]:
    def setattr_(self: Any, name: str, value: Any) -> None:
        if type(self) is cls or name in names:  # dataclasses' frozen rule, and message
            raise dataclasses.FrozenInstanceError(f"cannot assign to field {name!r}")
        object.__setattr__(self, name, value)  # a subclass's own attribute

    return _named(setattr_, cls, "__setattr__")


def _frozen_delattr_fn(cls: type, names: frozenset[str]) -> Callable[[Any, str], None]:
    def delattr_(self: Any, name: str) -> None:
        if type(self) is cls or name in names:
            raise dataclasses.FrozenInstanceError(f"cannot delete field {name!r}")
        object.__delattr__(self, name)

    return _named(delattr_, cls, "__delattr__")


def _uncompiled(cls: type, params: dict[str, Any]) -> bool:
    """Whether ``cls`` can be made without compiling anything (see :func:`_process`).

    Only a class of its own (no dataclass among its bases: under one, dataclasses checks and
    builds the hierarchy itself), without slots, that leaves ``__init__`` and attribute
    setting to the decorator, with no ``InitVar``.
    """
    if params.get("slots", False) or not params.get("init", True):
        return False
    if any(dataclasses.is_dataclass(base) for base in cls.__mro__[1:]):
        return False
    if any(name in cls.__dict__ for name in ("__init__", "__setattr__", "__delattr__")):
        return False  # dataclasses keeps the class's __init__, refuses a frozen one's setattr
    if any("__setattr__" in base.__dict__ for base in cls.__mro__[1:-1]):
        return False  # a mixin's __setattr__: dataclasses' __init__ goes through it
    import inspect

    return not any(_is_init_var(a, cls) for a in inspect.get_annotations(cls).values())


def _is_init_var(annotation: Any, cls: type) -> bool:
    """An ``InitVar`` annotation, also as a string and under another name (as dataclasses)."""
    if annotation is dataclasses.InitVar or isinstance(annotation, dataclasses.InitVar):
        return True
    if not isinstance(annotation, str):
        return False
    import sys

    head = annotation.split("[", 1)[0].strip()
    module, _, name = head.rpartition(".")
    defined_in = sys.modules.get(cls.__module__)
    namespace = vars(defined_in) if defined_in is not None else {}
    if module:
        owner = namespace.get(module)
        return getattr(owner, name, None) is dataclasses.InitVar or name == "InitVar"
    return namespace.get(name) is dataclasses.InitVar or name == "InitVar"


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
    # A record without slots is built now and then (a config, a save's result): its __init__
    # and its frozen guard are closures too, and dataclasses compiles nothing.  With slots
    # (the records built in the tick), dataclasses' compiled __init__ runs at C speed.  Not
    # under a base compiled the other way (dataclasses refuses to mix frozen and not).
    uncompiled = _uncompiled(cls, params)
    own_doc = cls.__dict__.get("__doc__")
    init_wanted = params.get("init", True)
    if uncompiled:
        params.update(init=False, frozen=False)
    new_cls: type = dataclasses.dataclass(cls, repr=False, eq=False, **params)
    fields = dataclasses.fields(new_cls)
    methods: dict[str, Any] = {}
    if uncompiled:
        methods["__init__"] = _init_fn(new_cls, fields)
        if frozen:
            names = frozenset(f.name for f in fields)
            methods["__setattr__"] = _frozen_setattr_fn(new_cls, names)
            methods["__delattr__"] = _frozen_delattr_fn(new_cls, names)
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
    # What dataclasses records of the class: what was asked, not what it was asked to make
    # (a subclass, a dataclass of someone else's, is checked against these).
    asked = copy.copy(new_cls.__dataclass_params__)  # type: ignore[attr-defined]
    asked.init, asked.repr, asked.eq = init_wanted, want_repr, want_eq
    asked.frozen = frozen
    new_cls.__dataclass_params__ = asked  # type: ignore[attr-defined]
    abc.update_abstractmethods(new_cls)  # as dataclasses, now that the methods are in
    if uncompiled and not own_doc:  # dataclasses' doc from the signature, with ours
        import inspect

        new_cls.__doc__ = (new_cls.__name__
                           + str(inspect.signature(new_cls)).replace(" -> None", ""))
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
