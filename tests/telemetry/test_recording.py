"""The recording file format: round trip, and every way a file can be damaged."""

from __future__ import annotations

import struct
import zlib

import msgpack
import pytest

from robotd.telemetry_record import (
    MAGIC,
    RecordedMessage,
    RecordingError,
    RecordingReader,
    RecordingWriter,
)


def _write(path, count: int = 5) -> list[RecordedMessage]:
    messages = [RecordedMessage(1000.0 + i, i * 0.1, "asm" if i % 2 else "health",
                                msgpack.packb({"seq": i, "data": b"\x00\xff"}))
                for i in range(count)]
    with RecordingWriter(path, endpoints=["tcp://127.0.0.1:5555"], created_t=999.0) as writer:
        for m in messages:
            writer.write(m.recv_t, m.rel_s, m.topic, m.payload)
    return messages


def test_round_trip(tmp_path):
    path = tmp_path / "run.rtlm"
    written = _write(path)
    with RecordingReader(path) as reader:
        assert reader.header["format"] == 1
        assert reader.header["endpoints"] == ["tcp://127.0.0.1:5555"]
        assert reader.header["created_t"] == 999.0
        assert list(reader) == written
        assert reader.count == len(written)
    assert path.read_bytes().startswith(MAGIC)


def test_an_existing_file_is_kept_unless_overwrite(tmp_path):
    path = tmp_path / "run.rtlm"
    _write(path)
    with pytest.raises(RecordingError, match="exists"):
        RecordingWriter(path, endpoints=[], created_t=0.0)
    RecordingWriter(path, endpoints=[], created_t=0.0, overwrite=True).close()
    with RecordingReader(path) as reader:
        assert list(reader) == []


def test_a_truncated_file_reads_up_to_the_cut(tmp_path):
    path = tmp_path / "run.rtlm"
    written = _write(path)
    data = path.read_bytes()
    path.write_bytes(data[:-3])
    reader = RecordingReader(path)
    got: list[RecordedMessage] = []
    with pytest.raises(RecordingError, match=r"truncated at byte .* after 4 messages"):
        got.extend(reader)
    assert got == written[:4]
    reader.close()


def test_a_flipped_byte_is_caught_by_the_checksum(tmp_path):
    path = tmp_path / "run.rtlm"
    _write(path)
    data = bytearray(path.read_bytes())
    data[-5] ^= 0x40
    path.write_bytes(bytes(data))
    with RecordingReader(path) as reader, \
            pytest.raises(RecordingError, match=r"corrupt record .* after 4 messages .*checksum"):
        list(reader)


def test_an_absurd_length_is_damage_not_an_allocation(tmp_path):
    path = tmp_path / "run.rtlm"
    _write(path, count=0)
    with open(path, "ab") as out:
        out.write(struct.pack(">II", 2**31, 0))
    with RecordingReader(path) as reader, \
            pytest.raises(RecordingError, match="impossible record length"):
        list(reader)


def test_a_record_of_the_wrong_shape_is_corrupt(tmp_path):
    path = tmp_path / "run.rtlm"
    _write(path, count=0)
    body = msgpack.packb(["not", "a", "message"])
    with open(path, "ab") as out:
        out.write(struct.pack(">II", len(body), zlib.crc32(body)) + body)
    with RecordingReader(path) as reader, \
            pytest.raises(RecordingError, match="not a message record"):
        list(reader)


@pytest.mark.parametrize(("content", "error"), [
    (b"", "not a robotd telemetry recording"),
    (b"\x89PNG\r\n\x1a\n" + b"\x00" * 100, "not a robotd telemetry recording"),
    (b"robotd telemetry recording vX\n", "not a robotd telemetry recording"),
    (b"robotd telemetry recording v2\n", "format v2, this robotd reads v1"),
    (MAGIC, "no header"),
    (MAGIC + b"\x00\x00", "truncated at byte"),
])
def test_files_that_are_not_recordings(tmp_path, content, error):
    path = tmp_path / "x.rtlm"
    path.write_bytes(content)
    with pytest.raises(RecordingError, match=error):
        RecordingReader(path)


def test_unreadable_paths(tmp_path):
    with pytest.raises(RecordingError, match="cannot open"):
        RecordingReader(tmp_path / "missing")
    with pytest.raises(RecordingError, match="cannot open"):
        RecordingReader(tmp_path)
    with pytest.raises(RecordingError, match="cannot create"):
        RecordingWriter(tmp_path / "no" / "dir" / "x", endpoints=[], created_t=0.0)


@pytest.mark.skipif(not __import__("os").path.exists("/dev/full"), reason="needs /dev/full")
def test_a_full_disk_at_close_is_a_recording_error_not_an_os_error():
    writer = RecordingWriter("/dev/full", endpoints=[], created_t=0.0, overwrite=True)
    writer.write(1.0, 0.0, "health", msgpack.packb({"seq": 1}))
    with pytest.raises(RecordingError, match=r"cannot write /dev/full: No space left on "
                                             r"device \(of 1 messages"):
        writer.close()
    writer.close()  # closed for good: idempotent
