"""A writer killed with SIGKILL at random points of its saves: always the old or the new
generation on disk, whole, never a mix, and never a damaged file."""

from __future__ import annotations

import os
import random
import signal
import struct
import time
from pathlib import Path

import pytest

from robotd.persist import TableSet, TableStore, read_file
from robotd.persist.transfer import export_tables

from .tables_helpers import SIGNATURE, loaded, make_learner, plain

KILLS = 220
_MESSAGE = struct.Struct("<cQ")  # b"S"/b"D" (save started / done), generation


def tables_for(generation: int) -> TableSet:
    """Tables whose every part depends on the generation, so a mix of two is detectable."""
    learner = make_learner(generation % 97, n_states=8, n_edges=20)
    learner["generation"] = generation
    return TableSet(tables={"approach": learner, "push": {**learner, "n_updates": generation}},
                    plan={"pbig": [{"pf": f"seen-{generation}",
                                    "action_pattern": SIGNATURE["patterns"][generation % 3],
                                    "reliability": 0.5, "count": generation, "children": []}]},
                    signature=SIGNATURE, robot_id=f"gen-{generation}")


def _writer(state_dir: str, pipe_w: int) -> None:
    """The child: save generation after generation until killed."""
    try:
        store = TableStore(state_dir)
        store.lock()  # as the daemon does; the kernel drops it when the process dies
        loaded = store.load()
        generation = loaded.file.header.generation if loaded.file else 0
        while True:
            generation += 1
            os.write(pipe_w, _MESSAGE.pack(b"S", generation))
            saved = store.save(tables_for(generation))
            assert saved.generation == generation
            os.write(pipe_w, _MESSAGE.pack(b"D", generation))
    finally:
        os._exit(1)


def _spawn(state_dir: Path) -> tuple[int, int]:
    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child never returns
        os.close(read_fd)
        _writer(str(state_dir), write_fd)
    os.close(write_fd)
    return pid, read_fd


def _read_all(fd: int) -> bytes:
    chunks = []
    while chunk := os.read(fd, 65536):
        chunks.append(chunk)
    os.close(fd)
    return b"".join(chunks)


@pytest.mark.slow
def test_sigkill_during_saves_leaves_the_old_or_the_new_generation(tmp_path: Path) -> None:
    rng = random.Random(6)
    state_dir = tmp_path / "state"
    on_disk = 0  # the generation the last check found
    in_flight_kills = 0
    for _ in range(KILLS):
        pid, read_fd = _spawn(state_dir)
        first = os.read(read_fd, _MESSAGE.size)  # wait until the child is saving
        assert first[:1] == b"S"
        # One save takes ~1-3 ms here (fsync-bound); kill anywhere in the next few.
        time.sleep(rng.uniform(0.0, 0.006))
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        messages = first + _read_all(read_fd)
        started = done = on_disk
        for i in range(0, len(messages) - len(messages) % _MESSAGE.size, _MESSAGE.size):
            kind, generation = _MESSAGE.unpack_from(messages, i)
            if kind == b"S":
                started = generation
            else:
                done = generation
        allowed = {done, started}
        in_flight_kills += started > done

        result = TableStore(state_dir).load(expected_signature=SIGNATURE)
        assert result.events == [], result.events  # nothing damaged, no fallback
        generation = 0 if result.file is None else loaded(result).header.generation
        assert generation in allowed, (generation, allowed)
        on_disk = generation
        if generation == 0:  # killed inside the very first save: nothing was published
            continue
        expected = tables_for(generation)
        assert loaded(result).tables.tables == plain(expected.tables)
        assert loaded(result).tables.plan == plain(expected.plan)
        assert loaded(result).tables.robot_id == expected.robot_id
        names = set(os.listdir(state_dir))
        assert not any("corrupt" in name for name in names), names
        if generation > 1:
            # The backup is the generation before, or (killed after the backup was linked
            # but before the rename) the same one; whole either way.
            previous = read_file(state_dir / "tables.rbt.prev")
            assert previous.header.generation in (generation - 1, generation)
            assert previous.tables.tables == plain(
                tables_for(previous.header.generation).tables)
    # The kills really landed inside saves, not only between them.
    assert in_flight_kills > KILLS // 2, in_flight_kills


def test_export_while_a_writer_saves_is_always_one_whole_generation(tmp_path: Path) -> None:
    state_dir = tmp_path / "state"
    pid, read_fd = _spawn(state_dir)
    try:
        assert os.read(read_fd, _MESSAGE.size)[:1] == b"S"
        while not (state_dir / "tables.rbt").exists():
            time.sleep(0.001)
        generations = set()
        for i in range(60):
            out = tmp_path / f"export-{i}.rbt"
            result = export_tables(state_dir, str(out))
            exported = read_file(out)
            assert exported.header.generation == result.file.header.generation
            assert exported.tables.tables == plain(tables_for(exported.header.generation).tables)
            generations.add(exported.header.generation)
        assert len(generations) > 5  # the writer really was saving meanwhile
    finally:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        _read_all(read_fd)
