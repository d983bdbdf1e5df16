"""``record`` behaves as ``dataclasses.dataclass`` does, class by class, side by side."""

from __future__ import annotations

import copy
import dataclasses
import pickle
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


def test_a_frozen_record_refuses_assignment_and_a_slotted_one_new_attributes() -> None:
    _, rec_cls = _pair({"frozen": True, "slots": True})
    rec = rec_cls(1.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        rec.x_mm = 2.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        del rec.x_mm
    assert not hasattr(rec, "__dict__")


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
