"""TableStore: generations, the backup, damaged files moved aside, refusals, the lock."""

from __future__ import annotations

import errno
import os
from pathlib import Path
from typing import Any

import pytest

from robotd.errors import TableError
from robotd.persist import (
    IncompatibleTableError,
    SignatureMismatchError,
    StateDirLockedError,
    TableStore,
    pack_tables,
)

from .tables_helpers import SIGNATURE, learner_of, loaded, make_tables, plain, rewrite_header


class Events:
    def __init__(self) -> None:
        self.seen: list[tuple[str, dict[str, Any]]] = []

    def __call__(self, kind: str, detail: dict[str, Any]) -> None:
        self.seen.append((kind, detail))

    @property
    def kinds(self) -> list[str]:
        return [kind for kind, _ in self.seen]


def _names(folder: Path) -> list[str]:
    return sorted(os.listdir(folder))


def test_a_missing_state_dir_is_created_and_starts_fresh(tmp_path: Path) -> None:
    store = TableStore(tmp_path / "a" / "b")
    result = store.load()
    assert result.file is None and result.tables is None and result.events == []
    assert (tmp_path / "a" / "b").is_dir()


def test_generations_and_the_backup(tmp_path: Path) -> None:
    store = TableStore(tmp_path)
    first = store.save(make_tables(1))
    second = store.save(make_tables(2))
    assert (first.generation, second.generation) == (1, 2)
    assert _names(tmp_path) == ["tables.rbt", "tables.rbt.prev"]
    result = TableStore(tmp_path).load(expected_signature=SIGNATURE)
    assert loaded(result).header.generation == 2
    assert loaded(result).tables.tables == plain(make_tables(2).tables)
    assert result.path == str(tmp_path / "tables.rbt")
    # The backup is exactly the previous generation.
    os.replace(tmp_path / "tables.rbt.prev", tmp_path / "tables.rbt")
    assert loaded(TableStore(tmp_path).load()).tables.tables == plain(make_tables(1).tables)


def test_created_time_is_kept_and_generation_continues_across_stores(tmp_path: Path) -> None:
    clock = iter([100.0, 200.0, 300.0])
    TableStore(tmp_path, wall_clock=lambda: next(clock)).save(make_tables())
    store = TableStore(tmp_path, wall_clock=lambda: next(clock))
    store.save(make_tables())  # no load first: the generation is read from the disk
    header = loaded(TableStore(tmp_path).load()).header
    assert (header.generation, header.created_s, header.saved_s) == (2, 100.0, 200.0)


def test_robot_id_is_stamped_when_the_tables_name_none(tmp_path: Path) -> None:
    store = TableStore(tmp_path, robot_id="robot-b")
    store.save(make_tables(robot_id=""))
    assert loaded(store.load()).tables.robot_id == "robot-b"
    store.save(make_tables(robot_id="robot-a"))
    assert loaded(store.load()).tables.robot_id == "robot-a"
    # the same for tables packed beforehand (the daemon's snapshots)
    store.save(pack_tables(make_tables(robot_id="")))
    assert loaded(store.load()).tables.robot_id == "robot-b"
    store.save(pack_tables(make_tables(robot_id="robot-a")))
    assert loaded(store.load()).tables.robot_id == "robot-a"


def test_a_damaged_main_file_falls_back_to_the_backup_and_is_kept(tmp_path: Path) -> None:
    store = TableStore(tmp_path)
    store.save(make_tables(1))
    store.save(make_tables(2))
    damaged = bytearray((tmp_path / "tables.rbt").read_bytes())
    damaged[-3] ^= 0xFF
    (tmp_path / "tables.rbt").write_bytes(damaged)
    events = Events()
    result = TableStore(tmp_path, on_event=events, wall_clock=lambda: 0.0).load()
    assert loaded(result).header.generation == 1
    assert result.used_backup
    assert events.kinds == ["tables_corrupt", "tables_backup_used"]
    assert result.events == events.seen
    _, detail = events.seen[0]
    assert "body checksum mismatch" in detail["error"]
    assert detail["moved_to"].endswith("tables.rbt.corrupt-19700101T000000Z")
    assert "message" in detail and "\n" not in detail["message"]
    # Never deleted: the damaged bytes are where the event says.
    assert (tmp_path / "tables.rbt.corrupt-19700101T000000Z").read_bytes() == damaged
    assert _names(tmp_path) == ["tables.rbt.corrupt-19700101T000000Z", "tables.rbt.prev"]


def test_the_next_save_after_a_fallback_keeps_the_good_backup(tmp_path: Path) -> None:
    store = TableStore(tmp_path)
    store.save(make_tables(1))
    store.save(make_tables(2))
    damaged = bytearray((tmp_path / "tables.rbt").read_bytes())
    damaged[-1] ^= 1  # the header is intact: its generation is known and not reused
    (tmp_path / "tables.rbt").write_bytes(damaged)
    store = TableStore(tmp_path)
    assert loaded(store.load()).header.generation == 1
    store.save(make_tables(3))
    assert loaded(store.load()).header.generation == 3
    os.replace(tmp_path / "tables.rbt.prev", tmp_path / "tables.rbt")
    assert loaded(TableStore(tmp_path).load()).tables.tables == plain(make_tables(1).tables)


def test_both_damaged_starts_fresh_and_keeps_both(tmp_path: Path) -> None:
    (tmp_path / "tables.rbt").write_bytes(b"")
    (tmp_path / "tables.rbt.prev").write_bytes(b"\x89RBT\r\n\x1a\nxx")
    events = Events()
    result = TableStore(tmp_path, on_event=events, wall_clock=lambda: 0.0).load()
    assert result.file is None
    assert events.kinds == ["tables_corrupt", "tables_corrupt", "tables_fresh"]
    assert _names(tmp_path) == ["tables.rbt.corrupt-19700101T000000Z",
                                "tables.rbt.prev.corrupt-19700101T000000Z"]


def test_moving_aside_never_overwrites_an_earlier_copy(tmp_path: Path) -> None:
    for content in (b"first", b"second", b"third"):
        (tmp_path / "tables.rbt").write_bytes(content)
        TableStore(tmp_path, wall_clock=lambda: 0.0).load()
    stamp = "tables.rbt.corrupt-19700101T000000Z"
    assert (tmp_path / stamp).read_bytes() == b"first"
    assert (tmp_path / f"{stamp}-1").read_bytes() == b"second"
    assert (tmp_path / f"{stamp}-2").read_bytes() == b"third"


def test_a_missing_main_file_uses_the_backup(tmp_path: Path) -> None:
    store = TableStore(tmp_path)
    store.save(make_tables(1))
    store.save(make_tables(2))
    (tmp_path / "tables.rbt").unlink()
    events = Events()
    result = TableStore(tmp_path, on_event=events).load()
    assert loaded(result).header.generation == 1
    assert events.seen[0][1]["reason"] == "the current file is missing"


def test_another_signature_is_refused_and_nothing_moves(tmp_path: Path) -> None:
    TableStore(tmp_path).save(make_tables())
    before = (tmp_path / "tables.rbt").read_bytes()
    other = {**SIGNATURE, "states": {"gamma": 11, "delta": 12, "box_band": 4},
             "actions": [*SIGNATURE["actions"], "moveB"]}
    with pytest.raises(SignatureMismatchError) as info:
        TableStore(tmp_path).load(expected_signature=other)
    message = str(info.value)
    assert message.startswith(str(tmp_path / "tables.rbt"))
    assert "actions: ['moveB'] only here" in message
    assert "states.gamma: 11 here, 12 in the file" in message
    assert (tmp_path / "tables.rbt").read_bytes() == before
    assert _names(tmp_path) == ["tables.rbt"]


def test_a_newer_format_is_refused_and_nothing_moves(tmp_path: Path) -> None:
    TableStore(tmp_path).save(make_tables())
    newer = rewrite_header((tmp_path / "tables.rbt").read_bytes(), version=9)
    (tmp_path / "tables.rbt").write_bytes(newer)
    with pytest.raises(IncompatibleTableError, match="format version 9 is newer"):
        TableStore(tmp_path).load()
    assert _names(tmp_path) == ["tables.rbt"]


def test_save_moves_a_foreign_current_file_aside_instead_of_making_it_the_backup(
        tmp_path: Path) -> None:
    store = TableStore(tmp_path, wall_clock=lambda: 0.0)
    store.save(make_tables(1))
    store.save(make_tables(2))
    prev = (tmp_path / "tables.rbt.prev").read_bytes()
    (tmp_path / "tables.rbt").write_bytes(b"bit rot")
    result = store.save(make_tables(3))
    assert [kind for kind, _ in result.events] == ["tables_corrupt"]
    assert (tmp_path / "tables.rbt.prev").read_bytes() == prev
    assert (tmp_path / "tables.rbt.corrupt-19700101T000000Z").read_bytes() == b"bit rot"
    assert loaded(store.load()).header.generation == 3


def test_stale_temporary_files_are_removed_on_load(tmp_path: Path) -> None:
    TableStore(tmp_path).save(make_tables())
    (tmp_path / "tables.rbt.tmp").write_bytes(b"half a save")
    (tmp_path / "tables.rbt.prev.tmp").write_bytes(b"half a link")
    TableStore(tmp_path).load()
    assert _names(tmp_path) == ["tables.rbt"]


def test_without_hard_links_the_backup_is_a_copy(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def no_link(src: Any, dst: Any, **kw: Any) -> None:
        raise OSError(errno.EPERM, "Operation not permitted")

    store = TableStore(tmp_path)
    store.save(make_tables(1))
    monkeypatch.setattr(os, "link", no_link)
    store.save(make_tables(2))
    (tmp_path / "tables.rbt").write_bytes(b"x")
    result = TableStore(tmp_path, wall_clock=lambda: 0.0).load()  # move aside by rename
    assert loaded(result).header.generation == 1
    assert (tmp_path / "tables.rbt.corrupt-19700101T000000Z").read_bytes() == b"x"


def test_a_failed_save_leaves_the_files_as_they_were(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    store = TableStore(tmp_path)
    store.save(make_tables(1))
    before = _names(tmp_path), (tmp_path / "tables.rbt").read_bytes()

    def full_disk(fd: int) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full_disk)
    with pytest.raises(TableError, match="cannot save the tables: No space left on device"):
        store.save(make_tables(2))
    monkeypatch.undo()
    assert (_names(tmp_path), (tmp_path / "tables.rbt").read_bytes()) == before
    assert store.save(make_tables(2)).generation == 2


def test_unencodable_tables_fail_before_touching_the_disk(tmp_path: Path) -> None:
    store = TableStore(tmp_path)
    store.save(make_tables(1))
    bad = make_tables(2)
    learner_of(bad, "approach")["oops"] = {1, 2}
    with pytest.raises(TableError, match="cannot encode"):
        store.save(bad)
    assert _names(tmp_path) == ["tables.rbt"]


def test_check_writable(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    TableStore(tmp_path / "new").check_writable()
    assert _names(tmp_path / "new") == []
    (tmp_path / "file").write_text("x")
    with pytest.raises(TableError, match="not a directory"):
        TableStore(tmp_path / "file").check_writable()
    with pytest.raises(TableError, match="cannot create the state directory"):
        TableStore(tmp_path / "file" / "sub").check_writable()
    real_open = os.open

    def read_only(path: Any, flags: int, *args: Any) -> int:
        if str(path).endswith(".robotd-write-test"):
            raise OSError(errno.EROFS, "Read-only file system")
        return real_open(path, flags, *args)

    monkeypatch.setattr(os, "open", read_only)
    with pytest.raises(TableError, match="not writable: Read-only file system"):
        TableStore(tmp_path / "new").check_writable()
    monkeypatch.setattr(os, "open", real_open)

    def full(fd: int, data: bytes) -> int:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "write", full)  # the probe is created, but a full disk takes nothing
    with pytest.raises(TableError, match="not writable: No space left on device"):
        TableStore(tmp_path / "new").check_writable()
    assert _names(tmp_path / "new") == []  # and the probe is not left behind


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes to read-only directories")
def test_check_writable_on_a_read_only_directory(tmp_path: Path) -> None:
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        with pytest.raises(TableError, match="not writable"):
            TableStore(folder).check_writable()
    finally:
        folder.chmod(0o700)


def test_the_lock_is_exclusive_and_names_the_holder(tmp_path: Path) -> None:
    with TableStore(tmp_path) as first:
        first.lock()
        first.lock()  # idempotent
        with pytest.raises(StateDirLockedError, match=f"pid {os.getpid()}"):
            TableStore(tmp_path).lock()
    second = TableStore(tmp_path)
    second.lock()
    second.close()
    second.close()


def test_read_current_moves_nothing(tmp_path: Path) -> None:
    store = TableStore(tmp_path)
    store.save(make_tables(1))
    store.save(make_tables(2))
    loaded, data, from_backup = store.read_current()
    assert (loaded.header.generation, from_backup) == (2, False)
    assert data == (tmp_path / "tables.rbt").read_bytes() == store.read_bytes()
    (tmp_path / "tables.rbt").write_bytes(b"junk")
    loaded, _, from_backup = store.read_current()
    assert (loaded.header.generation, from_backup) == (1, True)
    assert _names(tmp_path) == ["tables.rbt", "tables.rbt.prev"]
    (tmp_path / "tables.rbt.prev").write_bytes(b"")
    with pytest.raises(TableError, match=r"wrong magic.*; .*empty file"):
        store.read_current()


def test_a_failing_event_callback_does_not_break_loading(tmp_path: Path) -> None:
    def broken(kind: str, detail: dict[str, Any]) -> None:
        raise RuntimeError("telemetry is down")

    (tmp_path / "tables.rbt").write_bytes(b"junk")
    assert TableStore(tmp_path, on_event=broken).load().file is None


def _not_a_tables_file(path: Path, kind: str) -> None:
    path.unlink(missing_ok=True)
    if kind == "directory":
        path.mkdir()
    elif kind == "fifo":
        os.mkfifo(path)
    else:  # larger than any tables file may be (sparse: no disk used)
        with open(path, "wb") as stream:
            stream.truncate(300 * 1024 * 1024)


@pytest.mark.parametrize("kind", ["directory", "fifo", "oversized"])
def test_what_is_no_tables_file_is_moved_aside_at_load_and_at_save(tmp_path: Path,
                                                                    kind: str) -> None:
    # A FIFO would block the reader for ever; a directory or a huge file refused the start
    # (with an intact backup beside it) and failed every save after.
    store = TableStore(tmp_path)
    store.save(make_tables(1))
    store.save(make_tables(2))
    _not_a_tables_file(tmp_path / "tables.rbt", kind)
    events = Events()
    result = TableStore(tmp_path, on_event=events, wall_clock=lambda: 0.0).load()
    assert loaded(result).header.generation == 1 and result.used_backup
    assert events.kinds == ["tables_corrupt", "tables_backup_used"]
    assert (tmp_path / "tables.rbt.corrupt-19700101T000000Z").exists()  # kept, not deleted
    # The same appearing while a daemon runs: the next save moves it aside and goes through.
    running = TableStore(tmp_path, wall_clock=lambda: 1.0)
    running.load()
    _not_a_tables_file(tmp_path / "tables.rbt", kind)
    result_save = running.save(make_tables(3))
    assert result_save.generation >= 2
    assert loaded(TableStore(tmp_path).load()).tables.tables == plain(make_tables(3).tables)
    assert [k for k, _ in result_save.events] == ["tables_corrupt"]


@pytest.mark.parametrize("kind", ["directory", "fifo"])
def test_a_backup_that_is_no_file_does_not_block_saving(tmp_path: Path, kind: str) -> None:
    store = TableStore(tmp_path, wall_clock=lambda: 0.0)
    store.save(make_tables(1))
    store.save(make_tables(2))
    _not_a_tables_file(tmp_path / "tables.rbt.prev", kind)
    store.save(make_tables(3))  # the backup's place is cleared (kept aside), the save goes on
    assert (tmp_path / "tables.rbt.prev.corrupt-19700101T000000Z").exists()
    assert read_generation(tmp_path / "tables.rbt") == 3
    assert read_generation(tmp_path / "tables.rbt.prev") == 2
    assert not (tmp_path / "tables.rbt.prev.tmp").exists()


def read_generation(path: Path) -> int:
    from robotd.persist import read_file

    return read_file(path).header.generation


def test_a_fifo_or_a_device_is_refused_at_once_by_the_reader(tmp_path: Path) -> None:
    from robotd.persist import read_file

    fifo = tmp_path / "x.rbt"
    os.mkfifo(fifo)
    with pytest.raises(TableError, match="is a FIFO, not a tables file"):
        read_file(fifo)  # returns at once: opened without blocking
    with pytest.raises(TableError, match="is a device, not a tables file"):
        read_file("/dev/zero")  # not 256 MiB of zeros first


def test_the_bytes_for_export_are_checked_by_their_checksums_not_decoded(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import robotd.persist.store as store_module

    store = TableStore(tmp_path)
    store.save(make_tables(1))
    store.save(make_tables(2))
    good = store.read_bytes()
    assert good == (tmp_path / "tables.rbt").read_bytes()

    def no_decode(*args: object, **kwargs: object) -> None:
        raise AssertionError("export decoded the file (20-30 ms on the tick)")

    monkeypatch.setattr(store_module, "decode", no_decode)
    assert store.read_bytes() == good
    # A damaged current file is still refused by its checksum: the backup goes out.
    data = bytearray(good)
    data[-5] ^= 0xFF
    (tmp_path / "tables.rbt").write_bytes(bytes(data))
    assert store.read_bytes() == (tmp_path / "tables.rbt.prev").read_bytes()
