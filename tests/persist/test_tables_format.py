"""The file format: round trips, the byte layout, and every kind of bad file."""

from __future__ import annotations

import hashlib
import os
import random
import stat
import struct
import tracemalloc
import zlib
from pathlib import Path
from typing import Any

import msgpack
import pytest

import robotd.persist.format as fmt
from robotd.errors import TableError
from robotd.persist import (
    MAGIC,
    CorruptTableError,
    IncompatibleTableError,
    Migrations,
    PackedTables,
    TableSet,
    decode,
    encode,
    pack_tables,
    read_file,
    signature_digest,
)
from robotd.persist.format import _HEADER, HEADER_BYTES, MAX_FILE_BYTES, read_bytes
from robotd.persist.migrations import Document
from robotd.persist.signature import canonical_json

from .tables_helpers import SIGNATURE, learner_of, make_tables, plain, rewrite_header


def _encode(tables: TableSet | PackedTables | None = None, generation: int = 7) -> bytes:
    return encode(tables or make_tables(), generation=generation, created_s=1000.5,
                  saved_s=2000.25)


def test_round_trip_keeps_everything_with_tuples_as_lists() -> None:
    tables = make_tables(3)
    loaded = decode(_encode(tables), "t.rbt")
    assert loaded.tables.tables == plain(tables.tables)
    assert loaded.tables.plan == plain(tables.plan)
    assert loaded.tables.signature == SIGNATURE
    assert loaded.tables.robot_id == "robot-a"
    assert loaded.header.generation == 7
    assert loaded.header.created_s == 1000.5
    assert loaded.header.saved_s == 2000.25
    assert loaded.migrated_from is None


def test_byte_layout_is_little_endian_with_explicit_widths() -> None:
    data = _encode()
    assert data[:8] == MAGIC == b"\x89RBT\r\n\x1a\n"
    assert HEADER_BYTES == 100 == _HEADER.size
    version, header_bytes, flags, generation = struct.unpack_from("<HHIQ", data, 8)
    assert (version, header_bytes, flags, generation) == (1, 100, 0, 7)
    created, saved, meta_len, body_len, meta_crc, body_crc = struct.unpack_from(
        "<ddQQII", data, 24)
    assert (created, saved) == (1000.5, 2000.25)
    assert len(data) == 100 + meta_len + body_len
    assert zlib.crc32(data[100:100 + meta_len]) == meta_crc
    assert zlib.crc32(data[100 + meta_len:]) == body_crc
    assert data[64:96] == signature_digest(SIGNATURE)
    assert struct.unpack_from("<I", data, 96)[0] == zlib.crc32(data[:96])
    meta = msgpack.unpackb(data[100:100 + meta_len])
    assert meta["robot"] == "robot-a"
    assert meta["learners"]["approach"] == {"kind": "spql", "n_actions": 5,
                                            "params": {"alpha": 0.1, "gamma": 0.95,
                                                       "epsilon": 0.1}}


def test_the_same_tables_encode_to_the_same_bytes() -> None:
    # Deterministic output: diffing two exports with cmp works, and nothing depends on
    # the platform (no native widths, no hash order).
    assert _encode(make_tables(1)) == _encode(make_tables(1))


def test_numpy_like_values_become_plain() -> None:
    class FakeFloat32:
        def tolist(self) -> float:
            return 0.25

    tables = make_tables()
    tables.tables["approach"]["q"][0][1][0] = FakeFloat32()
    loaded = decode(_encode(tables), "t.rbt")
    assert loaded.tables.tables["approach"]["q"][0][1][0] == 0.25


@pytest.mark.parametrize("bad", [{1, 2}, object(), 2**70])
def test_unencodable_values_are_a_table_error(bad: object) -> None:
    tables = make_tables()
    learner_of(tables, "approach")["extra"] = bad
    with pytest.raises(TableError, match="cannot encode"):
        _encode(tables)


def test_malformed_learner_state_is_refused_when_writing() -> None:
    tables = make_tables()
    tables.tables["approach"]["q"][0][2] = [1, 2]  # 2 visit counts for 5 actions
    with pytest.raises(TableError, match=r"tables\.approach\.q\[0\]"):
        _encode(tables)


def test_packed_tables_encode_to_the_same_bytes_as_the_tables() -> None:
    # The daemon packs on the tick thread; the file must not tell the two ways apart.
    tables = make_tables(3)
    packed = pack_tables(tables)
    assert isinstance(packed, PackedTables) and packed.robot_id == "robot-a"
    assert _encode(packed) == _encode(tables)
    renamed = decode(_encode(packed.with_robot_id("robot-b")), "t.rbt")
    assert renamed.tables.robot_id == "robot-b"
    assert renamed.tables.tables == plain(tables.tables)


def test_packing_refuses_what_encoding_refuses() -> None:
    tables = make_tables()
    tables.tables["approach"]["q"][0][2] = [1, 2]  # 2 visit counts for 5 actions
    with pytest.raises(TableError, match=r"tables\.approach\.q\[0\]"):
        pack_tables(tables)
    with pytest.raises(TableError, match="robot id"):
        _encode(pack_tables(make_tables()).with_robot_id("r" * 300))


def test_numpy_like_meta_is_plain_once_packed() -> None:
    class FakeInt:
        def tolist(self) -> int:
            return 5

    tables = make_tables()
    tables.tables["approach"]["n_actions"] = FakeInt()
    packed = pack_tables(tables)
    assert packed.meta["learners"]["approach"]["n_actions"] == 5
    assert decode(_encode(packed), "t.rbt").tables.tables == decode(
        _encode(tables), "t.rbt").tables.tables


def test_empty_file() -> None:
    with pytest.raises(CorruptTableError, match=r"^t\.rbt: empty file"):
        decode(b"", "t.rbt")


@pytest.mark.parametrize("data", [b"PK\x03\x04" + bytes(200), b"hello world, not tables",
                                  b"\x89PNG\r\n\x1a\n" + bytes(100)])
def test_wrong_magic(data: bytes) -> None:
    with pytest.raises(CorruptTableError, match="not a robotd tables file"):
        decode(data, "t.rbt")


def test_every_truncation_is_detected() -> None:
    data = _encode(make_tables(n_states=3, n_edges=4))
    for cut in range(len(data)):
        with pytest.raises(CorruptTableError, match=r"^t\.rbt: (truncated|empty)"):
            decode(data[:cut], "t.rbt")


def test_every_single_bit_flip_is_detected() -> None:
    data = bytearray(_encode(make_tables(n_states=3, n_edges=4)))
    rng = random.Random(0)
    for offset in range(len(data)):
        flipped = bytearray(data)
        flipped[offset] ^= 1 << rng.randrange(8)
        with pytest.raises(TableError, match=r"^t\.rbt: "):
            decode(bytes(flipped), "t.rbt")


def test_body_damage_is_named() -> None:
    data = bytearray(_encode())
    data[-5] ^= 0x40
    with pytest.raises(CorruptTableError, match="body checksum mismatch"):
        decode(bytes(data), "t.rbt")


def test_trailing_bytes_are_refused() -> None:
    with pytest.raises(CorruptTableError, match="3 unexpected bytes after the end"):
        decode(_encode() + b"abc", "t.rbt")


def test_newer_version_is_incompatible_not_corrupt() -> None:
    data = rewrite_header(_encode(), version=2)
    with pytest.raises(IncompatibleTableError,
                       match=r"format version 2 is newer than this robotd reads \(up to 1\)"):
        decode(data, "t.rbt")


def test_unknown_flags_are_incompatible() -> None:
    with pytest.raises(IncompatibleTableError, match="flags 0x4"):
        decode(rewrite_header(_encode(), flags=4), "t.rbt")


@pytest.mark.parametrize("field", ["meta_bytes", "body_bytes"])
@pytest.mark.parametrize("value", [2**63, 2**64 - 1, MAX_FILE_BYTES * 4])
def test_huge_length_fields_are_checked_against_the_file_size(field: str, value: int) -> None:
    data = rewrite_header(_encode(), **{field: value})
    with pytest.raises(CorruptTableError, match="truncated: the header announces"):
        decode(data, "t.rbt")


@pytest.mark.parametrize("header_bytes", [0, 12, 99, 5000, 65535])
def test_bad_header_size(header_bytes: int) -> None:
    data = bytearray(_encode())
    struct.pack_into("<H", data, 10, header_bytes)
    with pytest.raises(CorruptTableError, match=r"t\.rbt: (damaged header|truncated)"):
        decode(bytes(data), "t.rbt")


def test_signature_digest_must_match() -> None:
    data = rewrite_header(_encode(), digest=bytes(32))
    with pytest.raises(CorruptTableError, match="signature does not match its digest"):
        decode(data, "t.rbt")


def _frame(meta: object, body: object) -> bytes:
    """A file with valid checksums around arbitrary meta and body maps."""
    meta_b: bytes = msgpack.packb(meta, use_bin_type=True)
    body_b: bytes = msgpack.packb(body, use_bin_type=True)
    header = _HEADER.pack(MAGIC, 1, HEADER_BYTES, 0, 1, 0.0, 0.0, len(meta_b), len(body_b),
                          zlib.crc32(meta_b), zlib.crc32(body_b),
                          signature_digest(SIGNATURE), 0)[:-4]
    return header + struct.pack("<I", zlib.crc32(header)) + meta_b + body_b


GOOD_META = {"robot": "r", "signature": SIGNATURE, "learners": {}, "history": []}


@pytest.mark.parametrize(("meta", "body", "message"), [
    ([1, 2], {"tables": {}, "plan": {}}, "the meta must be a map"),
    ({**GOOD_META, "robot": 3}, {"tables": {}, "plan": {}}, "meta.robot"),
    (GOOD_META, {"plan": {}}, "body.tables"),
    (GOOD_META, {"tables": {}, "plan": []}, "the plan must be a map"),
    (GOOD_META, {"tables": {"a": 3}, "plan": {}}, "tables.a: a learner state must be a map"),
    (GOOD_META, {"tables": {"a": {"q": [[1, [0.5], [1]], [1, [0.1], [2]]]}}, "plan": {}},
     "appears twice"),
    (GOOD_META, {"tables": {"a": {"ltm": [[1, -1, 2, 0.5, 1]]}}, "plan": {}},
     "out of range"),
    (GOOD_META, {"tables": {}, "plan": {"s": [{"pf": "f", "action_pattern": "push",
                                                "count": -1}]}},
     "count"),
    # what the learners and the plan would refuse: a file with it could not be loaded
    (GOOD_META, {"tables": {"a": {"q": [[1, [float("nan")], [1]]]}}, "plan": {}},
     r"tables.a.q\[0\]: q values must be finite"),
    (GOOD_META, {"tables": {"a": {"q": [[1, [float("-inf")], [1]]]}}, "plan": {}},
     "q values must be finite"),
    (GOOD_META, {"tables": {"a": {"ltm": [[1, 0, 2, 5.0, 1]]}}, "plan": {}},
     r"reliability 5.0 is not a number in \[0, 1\]"),
    (GOOD_META, {"tables": {}, "plan": {"s": [{"pf": "f"}]}},
     r"plan.s\[0\].action_pattern: must be a name"),
    # a node firing a pattern its robot does not have (the signature lists them)
    (GOOD_META, {"tables": {}, "plan": {"s": [{"pf": "f", "action_pattern": "push",
                                                "children": [{"pf": "g",
                                                              "action_pattern": "fly"}]}]}},
     r"plan.s\[0\].children\[0\].action_pattern: 'fly' is no action pattern"),
    ({**GOOD_META, "signature": {**SIGNATURE, "filters": ["f"]}},
     {"tables": {}, "plan": {"s": [{"pf": "x", "action_pattern": "push"}]}},
     r"plan.s\[0\].pf: 'x' is no perception filter"),
    (GOOD_META, {"tables": {}, "plan": {"s": [{"pf": 1, "action_pattern": "push"}]}},
     r"plan.s\[0\].pf: must be a name"),
    (GOOD_META, {"tables": {}, "plan": {"s": [{"pf": "f", "action_pattern": "push",
                                                "designed": 1}]}},
     "designed: must be true or false"),
    (GOOD_META, {"tables": {}, "plan": {}, "x": msgpack.ExtType(5, b"ab")},
     "body is not valid msgpack .*extension type 5"),
])
def test_intact_frames_with_malformed_contents(meta: object, body: object,
                                               message: str) -> None:
    with pytest.raises(CorruptTableError, match=message):
        decode(_frame(meta, body), "t.rbt")


def test_non_string_map_keys_are_refused() -> None:
    body = msgpack.packb({"tables": {}, "plan": {}, 1: 2}, use_bin_type=True)
    meta = msgpack.packb(GOOD_META, use_bin_type=True)
    header = _HEADER.pack(MAGIC, 1, HEADER_BYTES, 0, 1, 0.0, 0.0, len(meta), len(body),
                          zlib.crc32(meta), zlib.crc32(body), signature_digest(SIGNATURE),
                          0)[:-4]
    data = header + struct.pack("<I", zlib.crc32(header)) + meta + body
    with pytest.raises(CorruptTableError, match="body is not valid msgpack"):
        decode(data, "t.rbt")


@pytest.mark.parametrize("where", ["body", "meta", "learner", "state", "plan"])
def test_deep_nesting_is_refused_without_recursion_errors(where: str) -> None:
    deep: object = []
    for _ in range(400):
        deep = [deep]
    meta: dict[str, Any] = dict(GOOD_META)
    body: dict[str, Any] = {"tables": {}, "plan": {}}
    if where == "body":
        body["x"] = deep
    elif where == "meta":
        meta["signature"] = {"x": deep}
    elif where == "learner":
        body["tables"] = {"a": {"goals": deep}}
    elif where == "state":
        body["tables"] = {"a": {"q": [[deep, [0.5], [1]]]}}
    else:
        body["plan"] = {"s": [{"pf": "f", "action_pattern": "push", "extra": deep}]}
    with pytest.raises(CorruptTableError, match="nested deeper than"):
        decode(_frame(meta, body), "t.rbt")


def test_read_file_names_the_path(tmp_path: Path) -> None:
    path = tmp_path / "tables.rbt"
    path.write_bytes(_encode())
    assert read_file(path).source == str(path)
    path.write_bytes(b"")
    with pytest.raises(CorruptTableError, match=f"^{path}: empty file"):
        read_file(path)
    with pytest.raises(TableError, match="cannot read: No such file"):
        read_file(tmp_path / "missing.rbt")
    with pytest.raises(TableError, match="is a directory"):
        read_file(tmp_path)


def test_reading_a_small_file_allocates_about_its_size(tmp_path: Path) -> None:
    # read(n) allocates n bytes up front: asking for the 256 MiB limit would reserve it on
    # every load and save (MemoryError on a 256 MB robot under heuristic overcommit).
    path = tmp_path / "tables.rbt"
    data = _encode()
    path.write_bytes(data)
    tracemalloc.start()
    try:
        assert read_bytes(path) == data
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 1024 * 1024, peak


def test_a_file_larger_than_the_limit_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "huge.rbt"
    with open(path, "wb") as stream:  # sparse: no disk space, no memory
        stream.truncate(MAX_FILE_BYTES + 1)
    with pytest.raises(CorruptTableError,
                       match=f"^{path}: {MAX_FILE_BYTES + 1} bytes, larger than any tables "
                             rf"file \(limit {MAX_FILE_BYTES}\)"):
        read_bytes(path)


def _fstat_reporting(size: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """``os.fstat`` as if the file were ``size`` bytes when opened (it grows while read)."""
    real_fstat = os.fstat

    def fstat(fd: int) -> os.stat_result:
        result = list(real_fstat(fd))
        result[stat.ST_SIZE] = size
        return os.stat_result(result)

    monkeypatch.setattr(os, "fstat", fstat)


def test_a_file_that_grows_while_read_is_read_whole(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "tables.rbt"
    data = _encode() * 40  # several growth chunks' worth, with the chunk made small
    path.write_bytes(data)
    monkeypatch.setattr(fmt, "_GROWTH_CHUNK_BYTES", 1000)
    _fstat_reporting(10, monkeypatch)
    assert read_bytes(path) == data


def test_a_file_that_grows_past_the_limit_while_read_is_refused(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "tables.rbt"
    path.write_bytes(b"x" * 5000)
    monkeypatch.setattr(fmt, "MAX_FILE_BYTES", 4096)
    monkeypatch.setattr(fmt, "_GROWTH_CHUNK_BYTES", 1000)
    _fstat_reporting(100, monkeypatch)
    with pytest.raises(CorruptTableError, match=f"^{path}: larger than any tables file$"):
        read_bytes(path)
    path.write_bytes(b"x" * 4096)  # exactly the limit is still a file
    assert read_bytes(path) == b"x" * 4096


# --- migrations -------------------------------------------------------------------------------


def test_an_older_version_is_migrated_through_the_registry() -> None:
    # A test-only version 2 that renames the plan; version 1 files are brought up to it.
    registry = Migrations(current_version=2)

    @registry.register(from_version=1)
    def _v1_to_v2(document: Document) -> Document:
        body = dict(document["body"])
        body["plan"] = {f"v2_{name}": nodes for name, nodes in body["plan"].items()}
        return {"meta": document["meta"], "body": body}

    loaded = decode(_encode(), "t.rbt", registry)
    assert loaded.migrated_from == 1
    assert set(loaded.tables.plan) == {"v2_pbig", "v2_charge"}
    assert loaded.header.format_version == 1


def test_a_version_without_migration_is_refused() -> None:
    registry = Migrations(current_version=3)

    @registry.register(from_version=2)
    def _v2_to_v3(document: Document) -> Document:
        return document

    with pytest.raises(IncompatibleTableError, match="older than this robotd can migrate"):
        decode(_encode(), "t.rbt", registry)


def test_a_failing_migration_is_a_clear_error() -> None:
    registry = Migrations(current_version=2)

    @registry.register(from_version=1)
    def _broken(document: Document) -> Document:
        return dict(document["meta"]["no such key"])

    with pytest.raises(IncompatibleTableError, match="cannot migrate from format version 1"):
        decode(_encode(), "t.rbt", registry)


def test_a_migration_must_produce_a_valid_document() -> None:
    registry = Migrations(current_version=2)
    registry.register(from_version=1)(lambda document: {"meta": document["meta"], "body": {}})
    with pytest.raises(CorruptTableError, match=r"t\.rbt \(migrated\): body.tables"):
        decode(_encode(), "t.rbt", registry)


def test_registering_migrations_is_checked() -> None:
    registry = Migrations(current_version=2)
    registry.register(from_version=1)(lambda d: d)
    with pytest.raises(ValueError, match="already registered"):
        registry.register(from_version=1)
    with pytest.raises(ValueError, match="must start at a version"):
        registry.register(from_version=2)
    with pytest.raises(ValueError):
        Migrations(current_version=0)


def test_the_garbage_collector_is_left_as_it_was() -> None:
    import gc

    data = _encode()
    assert gc.isenabled()
    decode(data, "t.rbt")
    with pytest.raises(CorruptTableError):
        decode(data[:-1], "t.rbt")
    assert gc.isenabled()
    gc.disable()
    try:
        decode(data, "t.rbt")
        _encode()
        assert not gc.isenabled()
    finally:
        gc.enable()


def test_signature_digest_is_sha256_of_the_canonical_json() -> None:
    # Other tools recompute it with any SHA-256 (docs/tables.md); ours is CPython's own.
    assert signature_digest(SIGNATURE) == hashlib.sha256(canonical_json(SIGNATURE)).digest()
    assert signature_digest({"a": 1}) == hashlib.sha256(b'{"a":1}').digest()


@pytest.mark.parametrize("rows", [
    # equal states in distinct lists, in one shared list, flat and nested
    [[[1, 2], 0, [3, 4], 0.5, 1], [[1, 2], 0, [3, 4], 0.5, 1]],
    [[[[1], "a"], 1, [[2], "b"], 1.0, 2], [[[1], "a"], 1, [[2], "b"], 1.0, 2]],
    [["s", 2, "t", 0.5, 1], ["s", 2, "t", 0.5, 1]],
])
def test_an_ltm_edge_twice_is_refused_however_its_states_are_held(rows: list[Any]) -> None:
    shared = [[5, 6], 0, [7], 1.0, 1]
    for ltm in (rows, [shared, [shared[0], 0, shared[2], 1.0, 1]]):
        body = {"tables": {"a": {"n_actions": 3, "ltm": ltm}}, "plan": {}}
        with pytest.raises(CorruptTableError, match=r"tables\.a\.ltm\[1\]: edge .* twice"):
            decode(_frame(GOOD_META, body), "t.rbt")


def test_ltm_edges_that_differ_in_one_part_are_all_kept() -> None:
    shared_s, shared_t = [1, 2], [3, 4]
    ltm = [[shared_s, 0, shared_t, 0.5, 1], [shared_s, 1, shared_t, 0.5, 1],
           [shared_t, 0, shared_s, 0.5, 1], [shared_s, 0, [3, 5], 0.5, 1],
           [[[1], 2], 0, shared_t, 1.0, 1], [[1, 2], 2**40, shared_t, 1.0, 1]]
    body = {"tables": {"a": {"ltm": ltm}}, "plan": {}}
    loaded = decode(_frame(GOOD_META, body), "t.rbt")
    assert len(loaded.tables.tables["a"]["ltm"]) == 6
