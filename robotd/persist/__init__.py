"""Learned tables on disk: crash-safe snapshots, and moving them between robots.

persist stores plain data (the learners' ``state_dict()``, the DBM trees, the signature of
the state and action spaces); it knows nothing of the learners themselves.  The daemon uses::

    store = TableStore(state_dir, on_event=telemetry_event)
    store.check_writable(); store.lock()
    loaded = store.load(signature)            # LoadResult: .tables is a TableSet or None
    saver = Autosaver.from_config(store, config.persist, clock=clock, on_event=...)
    ...every tick: saver.mark_dirty() when learning changed; saver.maybe_save(now_s, snap)
    ...episode end / SIGTERM / "save": saver.save_now(snap).result(timeout)
    saver.close(snap); store.close()

The file format is documented in docs/tables.md.  Nothing here imports numpy or OpenCV.

The tools for moving and comparing tables (``import_tables``, ``merge_tables``,
``diff_tables``...) are imported on first use: the daemon never needs them, and its start
should not pay for them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from robotd.lazy import lazy_getattr
from robotd.persist.autosave import Autosaver, SnapshotFn
from robotd.persist.errors import (
    CorruptTableError,
    IncompatibleTableError,
    SignatureMismatchError,
    StateDirLockedError,
)
from robotd.persist.format import (
    MAGIC,
    Header,
    PackedTables,
    TableFile,
    TableSet,
    decode,
    encode,
    pack_tables,
    read_file,
    read_header,
)
from robotd.persist.migrations import FORMAT_VERSION, MIGRATIONS, Migrations
from robotd.persist.signature import check_signature, signature_differences, signature_digest
from robotd.persist.store import EventFn, LoadResult, SaveResult, TableStore

if TYPE_CHECKING:
    from robotd.persist.diff import diff_tables
    from robotd.persist.merge import MergeReport, merge_tables
    from robotd.persist.summary import file_summary
    from robotd.persist.transfer import export_tables, import_tables, write_tables_file

# name -> the submodule that defines it, imported by __getattr__ when the name is first used.
_LAZY: dict[str, str] = {
    "diff_tables": "robotd.persist.diff",
    "MergeReport": "robotd.persist.merge",
    "merge_tables": "robotd.persist.merge",
    "file_summary": "robotd.persist.summary",
    "export_tables": "robotd.persist.transfer",
    "import_tables": "robotd.persist.transfer",
    "write_tables_file": "robotd.persist.transfer",
}

__getattr__ = lazy_getattr(__name__, _LAZY, globals())


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})


__all__ = [
    "FORMAT_VERSION",
    "MAGIC",
    "MIGRATIONS",
    "Autosaver",
    "CorruptTableError",
    "EventFn",
    "Header",
    "IncompatibleTableError",
    "LoadResult",
    "MergeReport",
    "Migrations",
    "PackedTables",
    "SaveResult",
    "SignatureMismatchError",
    "SnapshotFn",
    "StateDirLockedError",
    "TableFile",
    "TableSet",
    "TableStore",
    "check_signature",
    "decode",
    "diff_tables",
    "encode",
    "export_tables",
    "file_summary",
    "import_tables",
    "merge_tables",
    "pack_tables",
    "read_file",
    "read_header",
    "signature_differences",
    "signature_digest",
    "write_tables_file",
]
