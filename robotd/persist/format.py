r"""The tables file: a fixed binary header, a msgpack meta map, a msgpack body map.

Byte layout (all integers little-endian, docs/tables.md is the reference)::

    offset size  field
         0    8  magic b"\x89RBT\r\n\x1a\n"
         8    2  u16 format version
        10    2  u16 header size in bytes (100 in version 1; later versions append fields)
        12    4  u32 flags (0; a set bit is a feature this reader does not know)
        16    8  u64 generation (+1 per save)
        24    8  f64 created (Unix time, s)
        32    8  f64 saved (Unix time, s)
        40    8  u64 meta length
        48    8  u64 body length
        56    4  u32 CRC-32 of meta
        60    4  u32 CRC-32 of body
        64   32  SHA-256 of the signature's canonical JSON
        96    4  u32 CRC-32 of the header bytes before it (always the header's last 4 bytes)

then the meta map (robot id, signature, learner kinds and parameters, history), then the body
map (``tables`` and ``plan``), and nothing after.  No value is trusted before it is checked:
lengths against the file size before anything is sliced, checksums before msgpack sees a byte.
"""

from __future__ import annotations

import contextlib
import gc
import math
import os
import stat
import struct
import zlib
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import field
from typing import Any, BinaryIO

import msgpack

from robotd._version import __version__
from robotd.errors import TableError
from robotd.persist.errors import CorruptTableError, IncompatibleTableError
from robotd.persist.migrations import MIGRATIONS, Document, Migrations
from robotd.persist.plain import check_plain, describe, key_path
from robotd.persist.schema import check_learner_state, check_plan
from robotd.persist.signature import DIGEST_BYTES, signature_digest
from robotd.records import record

MAGIC = b"\x89RBT\r\n\x1a\n"
_PREFIX = struct.Struct("<8sHH")
_HEADER = struct.Struct(f"<8sHHIQddQQII{DIGEST_BYTES}sI")
HEADER_BYTES = _HEADER.size  # 100 in version 1
# Later versions may append header fields; a header beyond this is damage, not a feature.
MAX_HEADER_BYTES = 4096
# A robot's tables are around a megabyte; anything near this limit is not a tables file, and
# refusing it keeps a damaged length from making the loader read gigabytes.
MAX_FILE_BYTES = 256 * 1024 * 1024
MAX_ROBOT_ID_CHARS = 256
MAX_HISTORY = 32


@record(frozen=True)
class TableSet:
    """What one robot learned, as plain data: the part of a file a robot loads.

    ``tables`` maps a learner name to its ``state_dict()``; ``plan`` is the DBM trees;
    ``signature`` describes the state and action spaces; ``history`` lists where the tables
    came from (imports and merges), newest last.
    """

    tables: Mapping[str, Mapping[str, Any]]
    plan: Mapping[str, Any]
    signature: Mapping[str, Any]
    robot_id: str = ""
    history: list[dict[str, Any]] = field(default_factory=list)


@record(frozen=True)
class PackedTables:
    """A :class:`TableSet` checked and packed where it was made (:func:`pack_tables`).

    ``meta`` is the small meta map (robot id, signature, learner kinds, history), still a
    value; ``body`` the packed body map, the bulk of a file.  For a caller that wants the
    check and the packing done where the tables are made, and the plain objects freed there
    (the store and the autosaver take either form); the daemon hands over plain data, which
    the writer thread packs, off the tick (docs/tables.md, "Saving").
    """

    meta: Mapping[str, Any]
    body: bytes

    @property
    def robot_id(self) -> str:
        """The robot id in the meta ("" if none)."""
        robot = self.meta.get("robot")
        return robot if isinstance(robot, str) else ""

    def with_robot_id(self, robot_id: str) -> PackedTables:
        """The same tables under another robot id (the id is in the meta only)."""
        return PackedTables({**self.meta, "robot": robot_id}, self.body)


@record(frozen=True)
class Header:
    """The fixed fields at the start of a file."""

    format_version: int
    header_bytes: int
    flags: int
    generation: int
    created_s: float
    saved_s: float
    meta_bytes: int
    body_bytes: int
    meta_crc32: int
    body_crc32: int
    signature_digest: bytes


@record(frozen=True)
class TableFile:
    """A decoded file: its header, its contents, and where it came from."""

    header: Header
    tables: TableSet
    source: str
    file_bytes: int
    migrated_from: int | None = None  # the file's own version when it was migrated on load


# --- writing ---------------------------------------------------------------------------------


def _default(value: Any) -> Any:
    # numpy scalars and arrays (duck-typed: persist does not import numpy) become plain.
    tolist = getattr(value, "tolist", None)
    if callable(tolist):
        return tolist()
    raise TypeError(f"cannot store a value of type {type(value).__name__}")


def _pack(value: Any, what: str) -> bytes:
    try:
        packed: bytes = msgpack.packb(value, use_bin_type=True, default=_default)
    except (TypeError, ValueError, OverflowError) as exc:
        raise TableError(f"cannot encode the {what}: {exc}") from None
    return packed


def _meta_of(tables: TableSet) -> dict[str, Any]:
    learners = {
        name: {"kind": state.get("kind"), "n_actions": state.get("n_actions"),
               "params": state.get("params", {})}
        for name, state in tables.tables.items()
    }
    return {"robot": tables.robot_id, "signature": tables.signature, "learners": learners,
            "history": list(tables.history)[-MAX_HISTORY:], "writer": f"robotd {__version__}"}


def pack_tables(tables: TableSet) -> PackedTables:
    """``tables`` checked exactly as :func:`decode` checks, with the body packed.

    Raises :class:`TableError` (:class:`CorruptTableError` for contents a loader would
    refuse) as :func:`encode` does.
    """
    with _collector_paused():
        return _pack_tables(tables)


def _pack_tables(tables: TableSet) -> PackedTables:
    meta_value = _meta_of(tables)
    body_value = {"tables": tables.tables, "plan": tables.plan}
    body = _pack(body_value, "tables")
    try:
        # Exactly plain input packs to bytes that unpack to an equal value: checking the
        # input is checking what a loader will see ...
        _check_contents(meta_value, body_value, "<tables being saved>")
    except CorruptTableError:
        # ... otherwise (tuples, numpy values, or a real problem) check what was packed,
        # which is what the loader sees, and report the problem in the loader's words.
        meta = _pack(meta_value, "meta")
        _check_contents(_unpack(meta, "meta", "<tables being saved>"),
                        _unpack(body, "body", "<tables being saved>"), "<tables being saved>")
        meta_value = _unpack(meta, "meta", "<tables being saved>")  # plain from here on
    return PackedTables(meta_value, body)


def encode(tables: TableSet | PackedTables, *, generation: int, created_s: float,
           saved_s: float) -> bytes:
    """The bytes of a file holding ``tables`` (checked exactly as :func:`decode` checks)."""
    if not 0 <= generation < 2**64:
        raise TableError(f"generation {generation} out of range")
    if not (math.isfinite(created_s) and math.isfinite(saved_s)):
        raise TableError("the created and saved times must be finite")
    packed = tables if isinstance(tables, PackedTables) else pack_tables(tables)
    robot = packed.meta.get("robot")
    if not (isinstance(robot, str) and len(robot) <= MAX_ROBOT_ID_CHARS):
        raise TableError(f"robot id {robot!r:.80}: must be a string of at most "
                         f"{MAX_ROBOT_ID_CHARS} characters")
    meta, body = _pack(packed.meta, "meta"), packed.body
    header = _header_bytes(generation=generation, created_s=created_s, saved_s=saved_s,
                           meta=meta, body=body,
                           digest=signature_digest(packed.meta["signature"]))
    data = header + meta + body
    if len(data) > MAX_FILE_BYTES:
        raise TableError(f"the tables encode to {len(data)} bytes, more than a tables file "
                         f"may hold ({MAX_FILE_BYTES})")
    return data


def _header_bytes(*, generation: int, created_s: float, saved_s: float, meta: bytes,
                  body: bytes, digest: bytes, version: int = MIGRATIONS.current_version,
                  flags: int = 0) -> bytes:
    fields = _HEADER.pack(MAGIC, version, HEADER_BYTES, flags, generation, created_s, saved_s,
                          len(meta), len(body), zlib.crc32(meta), zlib.crc32(body), digest, 0)
    return fields[:-4] + struct.pack("<I", zlib.crc32(fields[:-4]))


# --- reading ---------------------------------------------------------------------------------


def read_header(data: bytes, source: str,
                migrations: Migrations = MIGRATIONS) -> Header:
    """Check the header, the lengths and both checksums of a whole file; msgpack not involved.

    Raises :class:`CorruptTableError` for damage and :class:`IncompatibleTableError` for a
    format version this robotd cannot read.
    """
    size = len(data)
    if size == 0:
        raise CorruptTableError(f"{source}: empty file (0 bytes)")
    if data[: len(MAGIC)] != MAGIC[: min(size, len(MAGIC))]:
        raise CorruptTableError(f"{source}: not a robotd tables file (wrong magic number "
                                f"{bytes(data[:8])!r})")
    if size < _PREFIX.size:
        raise CorruptTableError(f"{source}: truncated: {size} bytes, shorter than a header")
    _, version, header_bytes = _PREFIX.unpack_from(data)
    if not HEADER_BYTES <= header_bytes <= MAX_HEADER_BYTES:
        raise CorruptTableError(f"{source}: damaged header: header size {header_bytes} "
                                f"(expected {HEADER_BYTES} to {MAX_HEADER_BYTES})")
    if size < header_bytes:
        raise CorruptTableError(f"{source}: truncated: {size} bytes, shorter than its "
                                f"{header_bytes}-byte header")
    stored_crc = struct.unpack_from("<I", data, header_bytes - 4)[0]
    if zlib.crc32(data[: header_bytes - 4]) != stored_crc:
        raise CorruptTableError(f"{source}: damaged header (header checksum mismatch)")
    if version > migrations.current_version:
        raise IncompatibleTableError(
            f"{source}: format version {version} is newer than this robotd reads (up to "
            f"{migrations.current_version}); upgrade robotd to use these tables")
    if version < 1:
        raise CorruptTableError(f"{source}: damaged header: format version {version}")
    # Every version begins with the version-1 fields (later ones only append).
    (_, _, _, flags, generation, created_s, saved_s, meta_bytes, body_bytes, meta_crc,
     body_crc, digest, _) = _HEADER.unpack_from(data)
    if flags:
        raise IncompatibleTableError(f"{source}: uses format features this robotd does not "
                                     f"know (flags {flags:#x}); upgrade robotd")
    expected = header_bytes + meta_bytes + body_bytes  # Python ints: no overflow
    if expected > size:
        raise CorruptTableError(f"{source}: truncated: the header announces {expected} bytes, "
                                f"the file has {size}")
    if expected < size:
        raise CorruptTableError(f"{source}: {size - expected} unexpected bytes after the end "
                                f"of the tables ({expected} bytes announced)")
    if not (math.isfinite(created_s) and math.isfinite(saved_s)):
        raise CorruptTableError(f"{source}: damaged header: times are not finite")
    if zlib.crc32(data[header_bytes: header_bytes + meta_bytes]) != meta_crc:
        raise CorruptTableError(f"{source}: damaged meta data (checksum mismatch)")
    if zlib.crc32(data[header_bytes + meta_bytes:]) != body_crc:
        raise CorruptTableError(f"{source}: damaged tables (body checksum mismatch)")
    return Header(format_version=version, header_bytes=header_bytes, flags=flags,
                  generation=generation, created_s=created_s, saved_s=saved_s,
                  meta_bytes=meta_bytes, body_bytes=body_bytes, meta_crc32=meta_crc,
                  body_crc32=body_crc, signature_digest=bytes(digest))


def peek_generation(data: bytes) -> int | None:
    """The generation in an intact header, whatever the rest of the file; else ``None``.

    A damaged file's generation must not be reused by the next save.
    """
    if len(data) < _PREFIX.size or data[: len(MAGIC)] != MAGIC:
        return None
    header_bytes = _PREFIX.unpack_from(data)[2]
    if not HEADER_BYTES <= header_bytes <= min(len(data), MAX_HEADER_BYTES):
        return None
    if zlib.crc32(data[: header_bytes - 4]) != struct.unpack_from("<I", data,
                                                                 header_bytes - 4)[0]:
        return None
    generation: int = struct.unpack_from("<Q", data, 16)[0]
    return generation


def _refuse_ext(code: int, data: bytes) -> Any:
    raise ValueError(f"extension type {code} is not plain data")


def _string_keyed(pairs: Iterable[tuple[Any, Any]]) -> dict[str, Any]:
    result: dict[str, Any] = {}
    for key, value in pairs:
        if type(key) is not str:
            raise ValueError(f"map key {describe(key)} is not a string")
        result[key] = value
    return result


def _unpack(data: bytes, what: str, source: str) -> Any:
    """Plain data only, by construction: no extension types, string map keys.

    The hooks make a walk over the result unnecessary (it would cost more than the
    unpacking); a timestamp (ext -1) is read as its float Unix time.
    """
    try:
        # The limits default to the buffer's size (msgpack >= 1.0), so a length inside the
        # data can never make msgpack allocate more than the file holds.
        return msgpack.unpackb(data, raw=False, use_list=True, timestamp=1,
                               ext_hook=_refuse_ext, object_pairs_hook=_string_keyed)
    except Exception as exc:  # msgpack raises many types (ExtraData, StackError, ValueError..)
        raise CorruptTableError(f"{source}: {what} is not valid msgpack "
                                f"({type(exc).__name__}: {exc})") from None


def _check_contents(meta: Any, body: Any, source: str) -> None:
    for value, what in ((meta, "meta"), (body, "body")):
        if type(value) is not dict:
            raise CorruptTableError(f"{source}: the {what} must be a map, "
                                    f"not {type(value).__name__}")
    for key, kind in (("robot", str), ("signature", dict), ("learners", dict),
                      ("history", list)):
        if not isinstance(meta.get(key), kind):
            raise CorruptTableError(f"{source}: meta.{key} is missing or not a "
                                    f"{kind.__name__}")
    if len(meta["robot"]) > MAX_ROBOT_ID_CHARS:
        raise CorruptTableError(f"{source}: meta.robot is longer than {MAX_ROBOT_ID_CHARS}")
    if not all(isinstance(item, dict) for item in meta["history"]):
        raise CorruptTableError(f"{source}: meta.history holds a value that is not a map")
    tables, plan = body.get("tables"), body.get("plan")
    if type(tables) is not dict or not all(type(name) is str for name in tables):
        raise CorruptTableError(f"{source}: body.tables is missing or not a map")
    for name, state in tables.items():
        where = key_path(f"{source}: tables", name)
        check_learner_state(state, where)
        if type(state) is not dict:
            raise CorruptTableError(f"{where}: not exactly a map")
        _check_plain({k: v for k, v in state.items() if k not in ("q", "ltm")}, where)
    signature = meta["signature"]
    check_plan(plan, f"{source}: plan", patterns=_names(signature.get("patterns")),
               filters=_names(signature.get("filters")))
    _check_plain(plan, f"{source}: plan")
    _check_plain(meta, f"{source}: meta")
    _check_plain({k: v for k, v in body.items() if k not in ("tables", "plan")},
                 f"{source}: body")


def _names(value: Any) -> frozenset[str] | None:
    """A signature's list of names, or None where it has none (an older or a test one)."""
    if isinstance(value, list) and all(isinstance(v, str) for v in value):
        return frozenset(value)
    return None


def _check_plain(value: Any, where: str) -> None:
    try:
        check_plain(value, where)
    except ValueError as exc:
        raise CorruptTableError(str(exc)) from None


@contextlib.contextmanager
def _collector_paused() -> Iterator[None]:
    """Pause the cyclic garbage collector while many objects are made and none freed.

    Unpacking a table makes ~10^5 lists; every 700 of them the collector would scan the
    young ones, and the older generations ever more often: it is 40 % of a load (msgpack's
    documentation recommends the same).  Only the collector's scheduling changes.
    """
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


def decode(data: bytes, source: str, migrations: Migrations = MIGRATIONS) -> TableFile:
    """Decode a whole file; ``source`` (usually the path) starts every error message.

    Raises :class:`~robotd.errors.TableError` (never anything else) for any input.
    """
    with _collector_paused():
        return _decode(data, source, migrations)


def _decode(data: bytes, source: str, migrations: Migrations) -> TableFile:
    header = read_header(data, source, migrations)
    meta_end = header.header_bytes + header.meta_bytes
    meta = _unpack(data[header.header_bytes: meta_end], "meta", source)
    body = _unpack(data[meta_end:], "body", source)
    _check_contents(meta, body, source)
    if signature_digest(meta["signature"]) != header.signature_digest:
        raise CorruptTableError(f"{source}: the signature does not match its digest")
    migrated_from = None
    if header.format_version < migrations.current_version:
        document: Document = migrations.upgrade({"meta": meta, "body": body},
                                                header.format_version, source)
        meta, body = document.get("meta"), document.get("body")
        _check_contents(meta, body, f"{source} (migrated)")
        migrated_from = header.format_version
    tables = TableSet(tables=body["tables"], plan=body["plan"], signature=meta["signature"],
                      robot_id=meta["robot"], history=meta["history"])
    return TableFile(header=header, tables=tables, source=source, file_bytes=len(data),
                     migrated_from=migrated_from)


def read_bytes(path: str | os.PathLike[str]) -> bytes:
    """The bytes of a file, refusing anything larger than a tables file may be.

    Only a regular file is read: a FIFO would block the reader for ever (opened without
    blocking, then refused), a device would be read up to the limit.  Both, and a directory,
    are :class:`CorruptTableError`: whatever sits under a tables file's name and is not one.
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        raise TableError(f"{os.fspath(path)}: cannot read: {exc.strerror or exc}") from None
    try:
        mode = os.fstat(fd).st_mode
    except OSError as exc:
        os.close(fd)
        raise TableError(f"{os.fspath(path)}: cannot read: {exc.strerror or exc}") from None
    if not stat.S_ISREG(mode):
        os.close(fd)
        kind = ("a directory" if stat.S_ISDIR(mode) else "a FIFO" if stat.S_ISFIFO(mode)
                else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode)
                else "a socket" if stat.S_ISSOCK(mode) else "not a regular file")
        raise CorruptTableError(f"{os.fspath(path)}: is {kind}, not a tables file")
    try:
        with os.fdopen(fd, "rb") as stream:
            size = os.fstat(stream.fileno()).st_size
            if size > MAX_FILE_BYTES:
                raise CorruptTableError(f"{os.fspath(path)}: {size} bytes, larger than any "
                                        f"tables file (limit {MAX_FILE_BYTES})")
            # read(n) allocates n bytes before reading: ask for the size fstat gave (+1 to
            # see growth), never for the limit (256 MiB on every load and save).
            data = stream.read(size + 1)
            if len(data) > size:  # it grew since fstat: read the rest, in bounded chunks
                data = _read_rest(stream, data, path)
    except OSError as exc:
        raise TableError(f"{os.fspath(path)}: cannot read: {exc.strerror or exc}") from None
    return data


_GROWTH_CHUNK_BYTES = 1024 * 1024


def _read_rest(stream: BinaryIO, head: bytes, path: str | os.PathLike[str]) -> bytes:
    """``head`` and the rest of ``stream``, refused as soon as it passes the size limit."""
    parts, total = [head], len(head)
    while total <= MAX_FILE_BYTES:
        chunk = stream.read(min(_GROWTH_CHUNK_BYTES, MAX_FILE_BYTES + 1 - total))
        if not chunk:
            return b"".join(parts)
        parts.append(chunk)
        total += len(chunk)
    raise CorruptTableError(f"{os.fspath(path)}: larger than any tables file")


def read_file(path: str | os.PathLike[str], migrations: Migrations = MIGRATIONS) -> TableFile:
    """Read and decode the tables file at ``path``."""
    return decode(read_bytes(path), os.fspath(path), migrations)

