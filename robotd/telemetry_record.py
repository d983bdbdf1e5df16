r"""The telemetry recording file: what ``robotd record`` writes and ``robotd replay`` reads.

Format (version 1), documented in ``docs/telemetry.md`` so other tools can read it::

    magic line   b"robotd telemetry recording v1\n"
    records      length (uint32, big-endian) | CRC-32 of the body (uint32, big-endian) | body

The body is msgpack.  The first record is a map (``format``, ``created_t``, ``endpoints``,
``robotd``); every later record is an array ``[recv_t, rel_s, topic, payload]``: the wall
time of receipt, the seconds since the recording started (monotonic, for replay timing),
the topic and the message's msgpack payload bytes exactly as received.

Every record carries its own checksum, so a damaged or truncated file is reported at the
record where it goes wrong, and everything before it still reads.
"""

from __future__ import annotations

import os
import struct
import zlib
from collections.abc import Iterator
from pathlib import Path
from types import TracebackType
from typing import IO, Any

import msgpack

from robotd._version import __version__
from robotd.errors import RobotdError
from robotd.records import record

FORMAT_VERSION = 1
MAGIC_PREFIX = b"robotd telemetry recording v"
MAGIC = MAGIC_PREFIX + b"%d\n" % FORMAT_VERSION
MAX_RECORD_BYTES = 64 * 1024 * 1024  # a larger length field is damage, not a record
_FRAME = struct.Struct(">II")
_END = object()  # the end of the file, between records


class RecordingError(RobotdError):
    """A recording cannot be written, or is unreadable, corrupt or of an unknown format."""


@record(frozen=True, slots=True)
class RecordedMessage:
    """One message of a recording."""

    recv_t: float  # wall clock at receipt, s since the epoch
    rel_s: float  # seconds since the recording started
    topic: str
    payload: bytes  # the msgpack map as received


class RecordingWriter:
    """Appends messages to a new recording file (never overwrites one unless told to)."""

    def __init__(self, path: str | os.PathLike[str], *, endpoints: list[str],
                 created_t: float, overwrite: bool = False) -> None:
        self.path = Path(path)
        flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if overwrite else os.O_EXCL)
        try:
            fd = os.open(self.path, flags, 0o644)
        except FileExistsError:
            raise RecordingError(f"{self.path} exists (use --force to overwrite it)") from None
        except OSError as exc:
            raise RecordingError(f"cannot create {self.path}: {exc.strerror or exc}") from None
        self._file: IO[bytes] | None = os.fdopen(fd, "wb")
        self._packer = msgpack.Packer(use_bin_type=True)
        self.count = 0
        self._write_raw(MAGIC)
        self._write_record({"format": FORMAT_VERSION, "created_t": created_t,
                            "endpoints": list(endpoints), "robotd": __version__})

    def write(self, recv_t: float, rel_s: float, topic: str, payload: bytes) -> None:
        """Append one message."""
        self._write_record([recv_t, rel_s, topic, payload])
        self.count += 1

    def _write_record(self, value: Any) -> None:
        body = self._packer.pack(value)
        self._write_raw(_FRAME.pack(len(body), zlib.crc32(body)) + body)

    def _write_raw(self, data: bytes) -> None:
        if self._file is None:
            raise RecordingError(f"{self.path} is closed")
        try:
            self._file.write(data)
        except OSError as exc:
            raise RecordingError(f"cannot write {self.path}: {exc.strerror or exc}") from None

    def flush(self) -> None:
        """Push what is buffered to the operating system."""
        if self._file is not None:
            try:
                self._file.flush()
            except OSError as exc:
                raise RecordingError(f"cannot write {self.path}: "
                                     f"{exc.strerror or exc}") from None

    def close(self) -> None:
        """Flush, fsync and close.  Idempotent."""
        file, self._file = self._file, None
        if file is None:
            return
        error: OSError | None = None
        try:
            file.flush()
            os.fsync(file.fileno())
        except OSError as exc:
            error = exc
        try:
            file.close()  # after a failed flush this tries again, fails again, and closes
        except OSError as exc:
            error = error or exc
        if error is not None:
            raise RecordingError(f"cannot write {self.path}: {error.strerror or error} (of "
                                 f"{self.count} messages, the last ones may be missing)")

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


class RecordingReader:
    """Reads a recording: :attr:`header` at once, the messages by iterating."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        try:
            self._file: IO[bytes] = open(self.path, "rb")  # noqa: SIM115 - closed in close()
        except OSError as exc:
            raise RecordingError(f"cannot open {self.path}: {exc.strerror or exc}") from None
        self.count = 0
        self._offset = 0
        try:
            self._check_magic()
            header = self._read_record()
        except BaseException:
            self.close()
            raise
        if header is _END:
            self.close()
            raise RecordingError(f"{self.path}: no header (the recording was cut short)")
        if not isinstance(header, dict):
            self.close()
            raise RecordingError(f"{self.path}: the first record is not a header map")
        self.header: dict[str, Any] = header

    def _check_magic(self) -> None:
        line = self._file.readline(64)
        self._offset = len(line)
        if not line.startswith(MAGIC_PREFIX) or not line.endswith(b"\n"):
            raise RecordingError(f"{self.path}: not a robotd telemetry recording")
        version = line[len(MAGIC_PREFIX):-1]
        if not version.isdigit():
            raise RecordingError(f"{self.path}: not a robotd telemetry recording")
        if int(version) != FORMAT_VERSION:
            raise RecordingError(f"{self.path}: recording format v{int(version)}, this robotd "
                                 f"reads v{FORMAT_VERSION}")

    def _read_record(self) -> Any:
        """The next record's decoded body, or :data:`_END` at a clean end of file."""
        start = self._offset
        frame = self._file.read(_FRAME.size)
        if not frame:
            return _END
        if len(frame) < _FRAME.size:
            raise self._truncated(start)
        length, crc = _FRAME.unpack(frame)
        if length > MAX_RECORD_BYTES:
            raise self._corrupt(start, f"impossible record length {length}")
        body = self._file.read(length)
        if len(body) < length:
            raise self._truncated(start)
        if zlib.crc32(body) != crc:
            raise self._corrupt(start, "checksum mismatch")
        self._offset = start + _FRAME.size + length
        try:
            return msgpack.unpackb(body, raw=False, strict_map_key=False)
        except Exception:  # msgpack raises several types
            raise self._corrupt(start, "not msgpack") from None

    def _truncated(self, offset: int) -> RecordingError:
        return RecordingError(f"{self.path}: truncated at byte {offset} after {self.count} "
                              "messages (the recording was cut short)")

    def _corrupt(self, offset: int, why: str) -> RecordingError:
        return RecordingError(f"{self.path}: corrupt record at byte {offset} after "
                              f"{self.count} messages ({why})")

    def __iter__(self) -> Iterator[RecordedMessage]:
        while True:
            start = self._offset
            value = self._read_record()
            if value is _END:
                return
            if (not isinstance(value, list) or len(value) != 4
                    or not all(isinstance(v, int | float) for v in value[:2])
                    or not isinstance(value[2], str) or not isinstance(value[3], bytes)):
                raise self._corrupt(start, "not a message record")
            self.count += 1
            yield RecordedMessage(float(value[0]), float(value[1]), value[2], value[3])

    def close(self) -> None:
        """Close the file.  Idempotent."""
        self._file.close()

    def __enter__(self) -> RecordingReader:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
