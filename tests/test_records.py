"""``record`` behaves as ``dataclasses.dataclass`` does, class by class, side by side."""

from __future__ import annotations

import copy
import dataclasses
import pickle
from dataclasses import InitVar as PassedOn
from dataclasses import field
from typing import Any

import pytest

from robotd.records import _record

PARAMS = [{"frozen": True}, {"frozen": True, "slots": True}, {}, {"slots": True}]


def _pair(params: dict[str, Any]) -> tuple[type, type]:
    """The same class body made by dataclasses and by record."""

    def body(decorate: Any) -> type:
        class Pose:
            x_mm: float
            y_mm: float = 0.0
            label: str = field(default="robot", compare=False)
            secret: int = field(default=7, repr=False)
            tags: tuple[str, ...] = field(default=(), hash=False)

        Pose.__qualname__ = "Pose"
        return decorate(**params)(Pose)  # type: ignore[no-any-return]

    return body(dataclasses.dataclass), body(_record)


@pytest.mark.parametrize("params", PARAMS, ids=str)
def test_repr_eq_and_hash_match_dataclasses(params: dict[str, Any]) -> None:
    ref_cls, rec_cls = _pair(params)
    samples = [((1.0,), {}), ((1.0, 2.0), {}), ((1.0, 2.0), {"label": "other"}),
               ((1.0,), {"secret": 9}), ((1.0,), {"tags": ("a",)}), ((3.0, 4.0), {})]
    refs = [ref_cls(*a, **k) for a, k in samples]
    recs = [rec_cls(*a, **k) for a, k in samples]
    for ref, rec in zip(refs, recs, strict=True):
        assert repr(rec) == repr(ref)
        assert "secret" not in repr(rec)
    for i in range(len(samples)):
        for j in range(len(samples)):
            assert (recs[i] == recs[j]) == (refs[i] == refs[j]), (samples[i], samples[j])
            assert (recs[i] != recs[j]) == (refs[i] != refs[j])
    assert rec_cls(1.0) != ref_cls(1.0)  # another class, as between two dataclasses
    assert rec_cls(1.0).__eq__(1.0) is NotImplemented
    if params.get("frozen"):
        for ref, rec in zip(refs, recs, strict=True):
            assert hash(rec) == hash(ref)  # the same fields hashed, the same way
        assert len({*recs}) == len({*refs})
    else:
        assert rec_cls.__hash__ is None  # mutable with eq: unhashable, as dataclasses'
        with pytest.raises(TypeError):
            hash(recs[0])


@pytest.mark.parametrize("params", PARAMS, ids=str)
def test_fields_replace_copy_and_pickle_see_a_dataclass(params: dict[str, Any]) -> None:
    _, rec_cls = _pair(params)
    rec = rec_cls(1.0, 2.0, tags=("t",))
    assert dataclasses.is_dataclass(rec_cls)
    assert [f.name for f in dataclasses.fields(rec)] == ["x_mm", "y_mm", "label", "secret",
                                                          "tags"]
    assert dataclasses.replace(rec, x_mm=5.0) == rec_cls(5.0, 2.0, tags=("t",))
    assert dataclasses.asdict(rec)["tags"] == ("t",)
    assert copy.deepcopy(rec) == rec
    assert rec_cls.__eq__.__qualname__ == "Pose.__eq__"
    assert rec_cls.__match_args__ == ("x_mm", "y_mm", "label", "secret", "tags")


@_record(frozen=True, slots=True)
class _PickledFrozen:
    a: int
    b: tuple[int, ...] = ()


@_record
class _PickledMutable:
    a: int


def test_records_pickle() -> None:
    for rec in (_PickledFrozen(1, (2, 3)), _PickledMutable(4)):
        assert pickle.loads(pickle.dumps(rec)) == rec


@pytest.mark.parametrize("slots", [False, True])
def test_a_frozen_record_refuses_assignment_as_a_frozen_dataclass(slots: bool) -> None:
    ref_cls, rec_cls = _pair({"frozen": True, "slots": slots})
    for cls in (ref_cls, rec_cls):
        rec = cls(1.0)
        for name in ("x_mm", "label"):
            with pytest.raises(dataclasses.FrozenInstanceError, match=name):
                setattr(rec, name, 2.0)
        # A new attribute: FrozenInstanceError; with slots, Python 3.11's frozen dataclass
        # raises TypeError (its __setattr__ names the class it replaced), as does the record.
        with pytest.raises((TypeError, dataclasses.FrozenInstanceError) if slots
                           else dataclasses.FrozenInstanceError):
            rec.new_attribute = 2.0
        with pytest.raises(dataclasses.FrozenInstanceError, match="x_mm"):
            del rec.x_mm
        assert rec.x_mm == 1.0
        assert dataclasses.replace(rec, x_mm=3.0).x_mm == 3.0
        assert hasattr(rec, "__dict__") is not slots


def test_a_frozen_record_normalises_in_post_init_and_a_plain_subclass_adds_attributes() -> None:
    @_record(frozen=True)
    class Speed:
        mm_s: float

        def __post_init__(self) -> None:
            object.__setattr__(self, "mm_s", float(self.mm_s))  # as a frozen dataclass does

    class Tagged(Speed):
        pass

    speed = Speed(3)  # type: ignore[arg-type]
    assert speed.mm_s == 3.0 and type(speed.mm_s) is float
    with pytest.raises(dataclasses.FrozenInstanceError):
        speed.mm_s = 4.0
    tagged = Tagged(1.0)
    tagged.note = "a subclass's own attribute"  # type: ignore[attr-defined]
    with pytest.raises(dataclasses.FrozenInstanceError):
        tagged.mm_s = 2.0

    @_record(frozen=True)
    class Faster(Speed):
        factor: float = 2.0

    assert Faster(1.0).factor == 2.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        Faster(1.0).factor = 3.0


def test_methods_of_the_class_body_are_kept() -> None:
    @_record(frozen=True)
    class Angle:
        deg: float

        def __eq__(self, other: object) -> bool:
            return isinstance(other, Angle) and self.deg % 360 == other.deg % 360

        def __hash__(self) -> int:
            return hash(self.deg % 360)

        def __repr__(self) -> str:
            return f"{self.deg} deg"

    assert Angle(10.0) == Angle(370.0)
    assert hash(Angle(10.0)) == hash(Angle(370.0))
    assert repr(Angle(10.0)) == "10.0 deg"


def test_a_record_holding_itself_prints_and_an_empty_one_compares() -> None:
    @_record
    class Node:
        children: list[Any] = field(default_factory=list)

    node = Node()
    node.children.append(node)
    assert repr(node).endswith("Node(children=[...])")

    @_record(frozen=True)
    class Empty:
        pass

    assert Empty() == Empty()
    assert hash(Empty()) == hash(Empty())


def test_a_subclass_compares_its_own_fields_and_those_it_inherits() -> None:
    @_record(frozen=True)
    class Base:
        a: int

    @_record(frozen=True)
    class Child(Base):
        b: int = 0

    assert Child(1, 2) == Child(1, 2)
    assert Child(1, 2) != Child(1, 3)
    assert Child(1, 2) != Base(1)
    assert repr(Child(1, 2)).endswith("Child(a=1, b=2)")


def _init_pair(params: dict[str, Any]) -> tuple[type, type]:
    def body(decorate: Any) -> type:
        class Plan:
            name: str
            gain: float = 1.0
            rows: list[int] = field(default_factory=list)
            cache: dict[str, int] = field(default_factory=dict, init=False)
            note: str = field(default="-", init=False)
            mode: str = field(default="learn", kw_only=True)

            def __post_init__(self) -> None:
                object.__setattr__(self, "cache", {"rows": len(self.rows)})

        Plan.__qualname__ = "Plan"
        return decorate(**params)(Plan)  # type: ignore[no-any-return]

    return body(dataclasses.dataclass), body(_record)


@pytest.mark.parametrize("params", [{"frozen": True}, {}], ids=str)
def test_init_binds_and_refuses_arguments_as_dataclasses_does(params: dict[str, Any]) -> None:
    import inspect

    ref_cls, rec_cls = _init_pair(params)
    assert str(inspect.signature(rec_cls)) == str(inspect.signature(ref_cls))
    calls: list[tuple[tuple[Any, ...], dict[str, Any]]] = [
        (("a",), {}), (("a", 2.0), {}), (("a", 2.0, [1, 2]), {}), ((), {"name": "b"}),
        (("a",), {"mode": "run", "rows": [3]})]
    for args, kwargs in calls:
        ref, rec = ref_cls(*args, **kwargs), rec_cls(*args, **kwargs)
        assert dataclasses.asdict(rec) == dataclasses.asdict(ref)
        assert rec.note == ref.note == "-"
    assert rec_cls("a").rows is not rec_cls("a").rows  # a fresh default from the factory
    bad: list[tuple[tuple[Any, ...], dict[str, Any]]] = [
        ((), {}), (("a", 1.0, [], "extra"), {}), (("a",), {"cache": {}}),
        (("a",), {"colour": "red"}), (("a",), {"name": "b"}), (("a", 1.0, [], "run"), {})]
    for args, kwargs in bad:
        for cls in (ref_cls, rec_cls):
            with pytest.raises(TypeError):
                cls(*args, **kwargs)


def test_a_required_field_after_a_default_is_refused_when_the_class_is_made() -> None:
    for decorate in (dataclasses.dataclass, _record):
        with pytest.raises(TypeError, match="non-default argument 'late' follows default"):
            @decorate(frozen=True)
            class Wrong:
                early: int = 0
                late: int  # type: ignore[misc]


@pytest.mark.parametrize("base_frozen", [True, False])
def test_frozen_and_mutable_do_not_mix_in_a_hierarchy_as_in_dataclasses(
        base_frozen: bool) -> None:
    for decorate in (dataclasses.dataclass, _record):
        @decorate(frozen=base_frozen)
        class Base:
            a: int = 0

        with pytest.raises(TypeError, match="cannot inherit"):
            @decorate(frozen=not base_frozen)
            class Child(Base):
                b: int = 0


def test_subclasses_of_records_mix_as_dataclasses_do() -> None:
    @_record(frozen=True)
    class Base:
        a: int = 0

    @_record(frozen=True, slots=True)
    class Slotted(Base):
        b: int = 0

    @dataclasses.dataclass(frozen=True)
    class Theirs(Base):  # someone else's dataclass under a record
        b: int = 1

    for cls in (Slotted, Theirs):
        child = cls(2, 3)
        assert (child.a, child.b) == (2, 3) and child == cls(2, 3) and child != cls(2, 4)
        with pytest.raises(dataclasses.FrozenInstanceError):
            child.a = 5
    with pytest.raises(TypeError, match="cannot inherit non-frozen"):
        @dataclasses.dataclass
        class Mutable(Base):
            b: int = 1
    params = ("init", "repr", "eq", "order", "unsafe_hash", "frozen")
    for kwargs in ({"frozen": True}, {}, {"frozen": True, "eq": False}, {"repr": False}):
        ref_cls, rec_cls = _pair(kwargs)
        assert ([getattr(rec_cls.__dataclass_params__, n) for n in params]
                == [getattr(ref_cls.__dataclass_params__, n) for n in params])


def test_the_class_bodys_own_init_and_setattr_are_kept_or_refused_as_dataclasses_does() -> None:
    for decorate in (dataclasses.dataclass, _record):
        @decorate(frozen=True)
        class Scaled:
            x: int

            def __init__(self, v: int) -> None:
                object.__setattr__(self, "x", v * 10)

        assert Scaled(2).x == 20

        @decorate
        class Absolute:
            x: int

            def __setattr__(self, name: str, value: int) -> None:
                object.__setattr__(self, name, abs(value))

        assert Absolute(-3).x == 3
        with pytest.raises(TypeError, match="Cannot overwrite attribute __setattr__"):
            @decorate(frozen=True)
            class Guarded:
                x: int

                def __setattr__(self, name: str, value: int) -> None:
                    raise AttributeError(name)


def _scaled(decorate: Any) -> Any:
    @decorate(frozen=True)
    class Scaled:
        x: int
        scale: PassedOn[int] = 1  # a string annotation (this module's __future__ import), aliased

        def __post_init__(self, scale: int) -> None:
            object.__setattr__(self, "x", self.x * scale)

    return Scaled


def test_an_init_var_under_another_name_is_passed_to_post_init() -> None:
    for decorate in (dataclasses.dataclass, _record):
        scaled = _scaled(decorate)
        assert scaled(2, 10).x == 20
        assert [f.name for f in dataclasses.fields(scaled)] == ["x"]


def test_introspection_and_errors_name_the_class() -> None:
    import abc
    import inspect
    import typing

    ref_cls, rec_cls = _init_pair({"frozen": True})
    assert rec_cls.__init__.__module__ == __name__
    assert typing.get_type_hints(rec_cls.__init__, localns={"Any": Any}) == typing.get_type_hints(
        ref_cls.__init__, localns={"Any": Any})
    with pytest.raises(TypeError, match=r"Plan\.__init__\(\)"):
        rec_cls()

    for decorate in (dataclasses.dataclass, _record):
        @decorate(frozen=True)
        class Undocumented:
            self: int  # a field called self, as dataclasses allows
            other: list[int] = field(default_factory=list)

        assert Undocumented(1).self == 1
        assert Undocumented.__doc__ == "Undocumented(self: 'int', other: 'list[int]' = <factory>)"
        assert str(inspect.signature(Undocumented)) == (
            "(self: 'int', other: 'list[int]' = <factory>) -> None")

        class Comparable(abc.ABC):  # noqa: PLW1641 (the records below hash)
            @abc.abstractmethod
            def __eq__(self, other: object) -> bool: ...

        @decorate(frozen=True)
        class Concrete(Comparable):
            x: int

        assert Concrete(1) == Concrete(1)  # the record's __eq__ makes it concrete
