"""Write docs/configuration.md from the config's dataclasses (run after changing a section).

``python scripts/gen_config_doc.py`` rewrites the file; with ``--check`` it exits 1 if the
file is out of date (the tests do this).
"""

from __future__ import annotations

import dataclasses
import inspect
import re
import sys
import typing
from pathlib import Path
from typing import Any

from robotd.config import Config

DOC = Path(__file__).resolve().parent.parent / "docs" / "configuration.md"

HEADER = """# Configuration

robotd reads one TOML file: `--config F`, else `/etc/robotd/robotd.toml` if it exists, else
the built-in defaults below.  Every key is optional; a table given in part changes only the
keys it names (`[vision.objects.box]` with `hue_min = 165` keeps the box's other values);
a table of named entries (`[vision.objects]`, `[actions.primitives]`, `[asm.pattern_actions]`)
gets new entries added and named ones changed, never removed: the hand-coded patterns, the
bump reflex and the charging patterns drive by the built-in primitives' names, so restrict
what a learned pattern may use with `[asm.pattern_actions]` instead.
Unknown keys, wrong types and values out of range are refused with one line naming the file,
the key and the value (exit code 2).  The example for a robot is `deploy/robotd.toml`.

`SIGHUP` re-reads the file (and applies the command line's options over it again, as at the
start).  An invalid file is logged and ignored.  Of a valid one, these keys take effect at
once: all of `[tick]` and `[log]`, `[run] episode_timeout_s`, `[telemetry] rates_hz`,
`[control] authorized_keys_dir`, and `[vision]`'s colour ranges (`objects`, for the same
labels), `cleanup` and `open_kernel_px`.  Every other key needs a restart (open devices and
sockets; tables learned in the running state and action spaces): a changed one keeps its
running value, and the reload names it in a warning and a `config` event
(`robotd/reload.py`).

This page is generated from `robotd/config.py` by `scripts/gen_config_doc.py` (a test checks
that it is up to date); the modules that use a section document what its values do.
"""


def _type_name(hint: Any) -> str:
    origin = typing.get_origin(hint)
    if origin is typing.Literal:
        return " \\| ".join(repr(a) for a in typing.get_args(hint)).replace("'", '"')
    if origin in (tuple, list):
        return "array"
    if origin is dict:
        return "table"
    if origin is not None and type(None) in typing.get_args(hint):
        inner = next(a for a in typing.get_args(hint) if a is not type(None))
        return f"{_type_name(inner)} (optional)"
    return {bool: "boolean", int: "integer", float: "number", str: "string"}.get(
        hint, getattr(hint, "__name__", str(hint)))


def _value(value: Any) -> str:
    if dataclasses.is_dataclass(value):
        return "(table)"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, tuple):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    if isinstance(value, dict):
        if all(dataclasses.is_dataclass(v) for v in value.values()):
            return "tables: " + ", ".join(value)
        return "{" + ", ".join(f"{k} = {_value(v)}" for k, v in value.items()) + "}"
    if value is None:
        return "(unset)"
    return repr(value)


def _comments(cls: type) -> dict[str, str]:
    """Field name -> the comment beside it (or on the lines just above it) in the source."""
    found: dict[str, str] = {}
    above: list[str] = []
    for raw in inspect.getsource(cls).splitlines():
        line = raw.strip()
        if line.startswith("#"):
            above.append(line.lstrip("# ").strip())
            continue
        match = re.match(r"(\w+): [^=]+=.*?(?:#\s*(.*))?$", line)
        if match and not line.startswith(("def ", "return")):
            text = " ".join([*above, match.group(2) or ""]).strip()
            if text:
                found[match.group(1)] = text
        above = []
    return found


def _section(lines: list[str], name: str, obj: Any) -> None:
    cls = type(obj)
    comments = _comments(cls)
    lines.append(f"## [{name}]")
    lines.append("")
    doc = inspect.getdoc(cls) or ""
    lines.append(doc)
    lines.append("")
    lines.append("| key | type | default | notes |")
    lines.append("| --- | --- | --- | --- |")
    hints = typing.get_type_hints(cls)
    nested: list[tuple[str, Any]] = []
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        note = comments.get(f.name, "").replace("|", "\\|")
        lines.append(f"| `{f.name}` | {_type_name(hints[f.name])} | {_value(value)} | {note} |")
        if isinstance(value, dict) and value and all(
                dataclasses.is_dataclass(v) for v in value.values()):
            nested.extend((f"{name}.{f.name}.{k}", v) for k, v in value.items())
    lines.append("")
    for sub_name, sub in nested:
        lines.append(f"### [{sub_name}]")
        lines.append("")
        values = ", ".join(f"`{f.name}` = {_value(getattr(sub, f.name))}"
                           for f in dataclasses.fields(sub))
        lines.append(values)
        lines.append("")


def render() -> str:
    """The whole page."""
    config = Config()
    lines = [HEADER]
    for f in dataclasses.fields(config):
        _section(lines, f.name, getattr(config, f.name))
    return "\n".join(lines).rstrip() + "\n"


def main() -> int:
    """Write or check the page."""
    text = render()
    if "--check" in sys.argv[1:]:
        if not DOC.exists() or DOC.read_text() != text:
            print(f"{DOC} is out of date: run python scripts/gen_config_doc.py",
                  file=sys.stderr)
            return 1
        return 0
    DOC.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
