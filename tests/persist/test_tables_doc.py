"""docs/tables.md is precise enough to read a file without robotd: its reader is run here."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path
from typing import Any, cast

import pytest

from robotd.persist import TableStore, signature_digest
from robotd.persist.format import _HEADER
from robotd.persist.signature import canonical_json

from .tables_helpers import SIGNATURE, make_tables, plain

DOC = Path(__file__).resolve().parents[2] / "docs" / "tables.md"


def _reader() -> Callable[[Path], tuple[int, Any, Any]]:
    text = DOC.read_text()
    section = text[text.index("### A reader in 15 lines"):]
    match = re.search(r"```python\n(.*?)```", section, re.S)
    assert match is not None
    code = match.group(1)
    assert len(code.strip().splitlines()) <= 16  # the import line and 15 lines
    namespace: dict[str, Any] = {}
    exec(compile(code, str(DOC), "exec"), namespace)
    return cast(Callable[[Path], tuple[int, Any, Any]], namespace["read_tables"])


def test_the_documented_reader_reads_a_real_file(tmp_path: Path) -> None:
    store = TableStore(tmp_path)
    store.save(make_tables(1))
    store.save(make_tables(2))
    generation, meta, body = _reader()(tmp_path / "tables.rbt")
    assert generation == 2
    assert meta["robot"] == "robot-a" and meta["signature"] == SIGNATURE
    assert body["tables"] == plain(make_tables(2).tables)
    assert body["plan"] == plain(make_tables(2).plan)


@pytest.mark.parametrize("damage", ["truncate", "flip"])
def test_the_documented_reader_detects_damage(tmp_path: Path, damage: str) -> None:
    TableStore(tmp_path).save(make_tables(1))
    path = tmp_path / "tables.rbt"
    data = bytearray(path.read_bytes())
    if damage == "truncate":
        del data[-10:]
    else:
        data[-10] ^= 1
    path.write_bytes(bytes(data))
    with pytest.raises(ValueError, match="truncated or damaged"):
        _reader()(path)


def test_the_documented_layout_matches_the_code() -> None:
    text = DOC.read_text()
    assert f'`"{_HEADER.format}"`' in text
    assert f"({_HEADER.size} bytes)" in text
    # The digest recipe in the doc is the one the code uses.
    assert 'json.dumps(signature, sort_keys=True, separators=(",", ":"), ensure_ascii=False' \
        in text.replace("\n", " ")
    import hashlib
    import json
    recipe = json.dumps(SIGNATURE, sort_keys=True, separators=(",", ":"), ensure_ascii=False,
                        allow_nan=False).encode("utf-8")
    assert recipe == canonical_json(SIGNATURE)
    assert hashlib.sha256(recipe).digest() == signature_digest(SIGNATURE)
