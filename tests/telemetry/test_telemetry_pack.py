"""The pure-Python telemetry encoder writes exactly what msgpack writes."""

from __future__ import annotations

import enum

import msgpack
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robotd.telemetry_pack import _STR_CACHE_MAX, _FastPacker, make_packer, pack_fast
from robotd.telemetry_schema import TOPICS, example_fields

_plain = st.recursive(
    st.none() | st.booleans() | st.integers(-2**63, 2**64 - 1) | st.floats()
    | st.text(max_size=40) | st.binary(max_size=40),
    lambda children: st.lists(children, max_size=20)
    | st.dictionaries(st.text(max_size=40) | st.integers(-5, 5), children, max_size=20),
    max_leaves=40)


def _reference(obj: object) -> bytes:
    return msgpack.packb(obj, use_bin_type=True)


@settings(max_examples=150, deadline=None)
@given(_plain)
def test_the_encoding_is_byte_for_byte_msgpack_s(obj):
    assert pack_fast(obj) == _reference(obj)


@pytest.mark.parametrize("size", [0, 15, 16, 31, 32, 255, 256, 65535, 65536])
def test_every_length_boundary(size):
    for obj in ("x" * size, b"x" * size, [0] * size, dict.fromkeys(range(size))):
        assert pack_fast(obj) == _reference(obj), (type(obj), size)


@pytest.mark.parametrize("value", [0, 127, 128, 255, 256, 65535, 65536, 2**32 - 1, 2**32,
                                   2**64 - 1, -1, -32, -33, -128, -129, -32768, -32769,
                                   -2**31, -2**31 - 1, -2**63, 0.0, -1.5, float("inf")])
def test_every_number_boundary(value):
    assert pack_fast(value) == _reference(value)


def test_the_telemetry_examples_encode_as_msgpack_does():
    for topic in TOPICS:
        message = {"v": 1, "seq": 7, "t": 1.7e9, "mono": 12.5, "robot": "r1",
                   **example_fields(topic)}
        assert pack_fast(message) == _reference(message)
        assert msgpack.unpackb(pack_fast(message)) == msgpack.unpackb(_reference(message))


class Level(enum.IntEnum):
    HIGH = 3


class Colour(enum.Enum):
    RED = "red"


def test_subclasses_pack_as_their_base_and_others_go_through_default():
    class Floaty(float):
        pass

    assert pack_fast({"a": Floaty(1.5), "b": Level.HIGH, "c": (1, 2), "d": bytearray(b"x")}) \
        == _reference({"a": 1.5, "b": 3, "c": [1, 2], "d": b"x"})
    pack = _FastPacker(lambda o: o.value if isinstance(o, enum.Enum) else o).pack
    assert pack({"c": Colour.RED}) == _reference({"c": "red"})
    with pytest.raises(TypeError, match="can not serialize 'object'"):
        pack_fast({"x": object()})
    with pytest.raises(TypeError):
        pack({"x": object()})  # default gave it back unchanged


def test_impossible_values_raise_what_msgpack_raises():
    with pytest.raises(OverflowError):
        pack_fast(2**64)
    with pytest.raises(OverflowError):
        pack_fast(-2**63 - 1)
    with pytest.raises(UnicodeEncodeError):
        pack_fast("\ud800")
    nested: list[object] = []
    nested.append(nested)
    with pytest.raises(ValueError, match="too deep"):
        pack_fast(nested)


def test_the_string_cache_is_bounded():
    packer = _FastPacker(None)
    for i in range(_STR_CACHE_MAX + 100):
        packer.pack(f"name-{i}")
    packer.pack("x" * 100)
    assert len(packer._strings) == _STR_CACHE_MAX
    assert "x" * 100 not in packer._strings


def test_make_packer_prefers_c_when_msgpack_has_it():
    pack = make_packer()
    assert pack({"a": [1, 2.5, b"\x00"]}) == _reference({"a": [1, 2.5, b"\x00"]})
    assert make_packer(prefer_c=False)({"a": 1}) == _reference({"a": 1})
