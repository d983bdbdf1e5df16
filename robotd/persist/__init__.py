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
"""

from robotd.persist.autosave import Autosaver, SnapshotFn
from robotd.persist.diff import diff_tables
from robotd.persist.errors import (
    CorruptTableError,
    IncompatibleTableError,
    SignatureMismatchError,
    StateDirLockedError,
)
from robotd.persist.format import (
    MAGIC,
    Header,
    TableFile,
    TableSet,
    decode,
    encode,
    read_file,
    read_header,
)
from robotd.persist.merge import MergeReport, merge_tables
from robotd.persist.migrations import FORMAT_VERSION, MIGRATIONS, Migrations
from robotd.persist.signature import check_signature, signature_differences, signature_digest
from robotd.persist.store import EventFn, LoadResult, SaveResult, TableStore
from robotd.persist.summary import file_summary
from robotd.persist.transfer import export_tables, import_tables, write_tables_file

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
    "read_file",
    "read_header",
    "signature_differences",
    "signature_digest",
    "write_tables_file",
]
