"""Property tests: whatever bytes the loader is given, it raises TableError or succeeds."""

from __future__ import annotations

import struct
import zlib
from typing import Any

import msgpack
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from robotd.errors import TableError
from robotd.persist import MAGIC, TableSet, decode, encode, signature_digest
from robotd.persist.format import _HEADER, HEADER_BYTES

from .tables_helpers import SIGNATURE, make_tables, plain

VALID = encode(make_tables(n_states=3, n_edges=4), generation=1, created_s=0.0, saved_s=0.0)
# Cheap examples (raw bytes) run many times; structured ones cost ~10 ms each to generate.
MANY = settings(max_examples=1000, deadline=None)
FAST = settings(max_examples=120, deadline=None,
                suppress_health_check=[HealthCheck.too_slow])


def _decode_or_table_error(data: bytes) -> None:
    try:
        decode(data, "fuzz.rbt")
    except TableError as exc:
        message = str(exc)
        assert message.startswith("fuzz.rbt"), message
        assert "\n" not in message


@MANY
@given(st.binary(max_size=2048))
def test_arbitrary_bytes(data: bytes) -> None:
    _decode_or_table_error(data)


@MANY
@given(st.binary(max_size=512))
def test_arbitrary_bytes_after_the_magic(tail: bytes) -> None:
    _decode_or_table_error(MAGIC + tail)


@MANY
@given(st.integers(0, len(VALID) - 1), st.binary(min_size=1, max_size=16),
       st.sampled_from(["overwrite", "insert", "delete"]))
def test_damaged_valid_files(offset: int, patch: bytes, how: str) -> None:
    if how == "overwrite":
        data = VALID[:offset] + patch + VALID[offset + len(patch):]
    elif how == "insert":
        data = VALID[:offset] + patch + VALID[offset:]
    else:
        data = VALID[:offset] + VALID[offset + len(patch):]
    if data == VALID:
        return
    try:
        decode(data, "fuzz.rbt")
    except TableError:
        return
    raise AssertionError("a damaged file was accepted")


plain_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**63), 2**64 - 1)
    | st.floats(allow_nan=True) | st.text(max_size=8) | st.binary(max_size=8),
    lambda children: st.lists(children, max_size=4)
    | st.dictionaries(st.text(max_size=6), children, max_size=4),
    max_leaves=10)

bodies = st.fixed_dictionaries(
    {"tables": st.dictionaries(st.text(max_size=4), plain_values, max_size=3)
     | plain_values,
     "plan": st.dictionaries(st.text(max_size=4), plain_values, max_size=3) | plain_values})


@FAST
@given(bodies, plain_values)
def test_intact_frames_with_arbitrary_contents(body: Any, meta_extra: Any) -> None:
    # Checksums are right, so only the content checks stand between msgpack and the caller.
    meta = {"robot": "r", "signature": SIGNATURE, "learners": {}, "history": [],
            "extra": meta_extra}
    meta_b = msgpack.packb(meta, use_bin_type=True)
    body_b = msgpack.packb(body, use_bin_type=True)
    header = _HEADER.pack(MAGIC, 1, HEADER_BYTES, 0, 1, 0.0, 0.0, len(meta_b), len(body_b),
                          zlib.crc32(meta_b), zlib.crc32(body_b),
                          signature_digest(SIGNATURE), 0)[:-4]
    _decode_or_table_error(header + struct.pack("<I", zlib.crc32(header)) + meta_b + body_b)


scalars = (st.none() | st.booleans() | st.integers(-2, 5) | st.floats() | st.text(max_size=2))
states = scalars | st.lists(scalars, max_size=3)
learner_like = st.fixed_dictionaries({
    "kind": st.sampled_from(["spql", "q"]) | scalars,
    "n_actions": st.integers(-1, 4) | scalars,
    "q": st.lists(st.lists(states | st.lists(scalars, max_size=4), max_size=4), max_size=4)
    | scalars,
    "ltm": st.lists(st.lists(states, min_size=5, max_size=5), max_size=4) | scalars,
})


@FAST
@given(st.dictionaries(st.text(max_size=3), learner_like, max_size=2))
def test_intact_frames_with_learner_shaped_garbage(tables: Any) -> None:
    meta = {"robot": "r", "signature": SIGNATURE, "learners": {}, "history": []}
    meta_b = msgpack.packb(meta, use_bin_type=True)
    body_b = msgpack.packb({"tables": tables, "plan": {}}, use_bin_type=True)
    header = _HEADER.pack(MAGIC, 1, HEADER_BYTES, 0, 1, 0.0, 0.0, len(meta_b), len(body_b),
                          zlib.crc32(meta_b), zlib.crc32(body_b),
                          signature_digest(SIGNATURE), 0)[:-4]
    _decode_or_table_error(header + struct.pack("<I", zlib.crc32(header)) + meta_b + body_b)


# --- what encode accepts, decode accepts -------------------------------------------------------

loose_scalars = (st.none() | st.booleans() | st.integers(-3, 2**64) | st.floats()
                 | st.text(max_size=3) | st.binary(max_size=3))
loose_values = st.recursive(
    loose_scalars,
    lambda children: st.lists(children, max_size=3) | st.tuples(children, children)
    | st.dictionaries(st.text(max_size=3) | st.integers(0, 3), children, max_size=3),
    max_leaves=8)
loose_states = st.integers(0, 5) | st.text(max_size=2) | st.tuples(st.integers(0, 3),
                                                                   st.integers(0, 3))
loose_learners = st.fixed_dictionaries(
    {"kind": st.just("spql"), "n_actions": st.just(2),
     "q": st.lists(st.tuples(loose_states, st.lists(st.floats(allow_nan=False)
                                                    | st.integers(0, 3),
                                                    min_size=2, max_size=2),
                             st.lists(st.integers(0, 3), min_size=2, max_size=2)),
                   max_size=4),
     "ltm": st.lists(st.tuples(loose_states, st.integers(0, 1), loose_states,
                               st.floats(0, 1), st.integers(0, 5)), max_size=4)},
    optional={"extra": loose_values, "goals": st.lists(loose_states, max_size=3)})


@FAST
@given(st.dictionaries(st.text(max_size=3), loose_learners, max_size=2), loose_values,
       st.dictionaries(st.text(max_size=3), loose_values, max_size=2))
def test_whatever_encode_accepts_decode_accepts(tables: Any, extra: Any, signature: Any) -> None:
    table_set = TableSet(tables=tables, plan={"s": [{"pf": 1, "action_pattern": "a",
                                                     "extra": extra}]},
                         signature=signature)
    try:
        data = encode(table_set, generation=1, created_s=0.0, saved_s=0.0)
    except TableError:
        event("refused when encoding")
        return
    event("encoded")
    loaded = decode(data, "fuzz.rbt")  # must not raise
    # Compared as msgpack bytes: a NaN that went in must come out, and NaN != NaN.
    assert msgpack.packb(loaded.tables.tables) == msgpack.packb(plain(tables))
