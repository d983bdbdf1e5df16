"""``robotd ctl``: the control socket from the command line (docs/control.md).

One request per invocation: ``status``, ``pause``, ``resume``, ``mode learn|run``, ``save``,
``export -o FILE``.  The endpoint is ``--endpoint``, else the one a running daemon wrote to
``--state-dir``'s ``endpoints.json``, else the default ``tcp://127.0.0.1:5556``.  A CURVE
server needs ``--server-key`` (its public key file) and ``--client-key`` (this client's
secret key file, authorised on the robot).  A refusal (``ok`` false) is one line on stderr
and exit code 2, as every error of the command line; no reply within ``--timeout`` likewise.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, TextIO

from robotd.config import ControlConfig
from robotd.endpoints_file import endpoint_of
from robotd.errors import UsageError

STATUS_KEYS = ("robot", "version", "mode", "paused", "tick", "rate_hz", "episode")


def control_endpoint(endpoint: str | None, state_dir: str | None) -> str:
    """The endpoint to ask: given, a running daemon's (``endpoints.json``), or the default."""
    if endpoint:
        return endpoint
    if state_dir:
        return endpoint_of(state_dir, "control")
    return ControlConfig().endpoint


def _request(args: argparse.Namespace) -> dict[str, Any]:
    if args.cmd == "mode":
        return {"cmd": "mode", "mode": args.mode}
    return {"cmd": args.cmd}


def _client(args: argparse.Namespace) -> Any:
    from robotd.control_client import ControlClient

    server_key = client_keys = None
    if args.server_key or args.client_key:
        if not (args.server_key and args.client_key):
            raise UsageError("a CURVE server needs both --server-key and --client-key")
        from robotd.curve import load_key_pair, read_key_file

        server_key = read_key_file(args.server_key)[0]
        client_keys = load_key_pair(args.client_key)
    if not args.timeout > 0:
        raise UsageError(f"--timeout must be positive, got {args.timeout:g}")
    return ControlClient(control_endpoint(args.endpoint, args.state_dir),
                         timeout_s=args.timeout, server_public_key=server_key,
                         client_keys=client_keys)


def cmd_ctl(args: argparse.Namespace) -> int:
    """Send one request; print the reply (a line per field, or ``--json``)."""
    from robotd.control_client import ControlError

    output: Path | str | None = None
    if args.cmd == "export":  # where it may go is checked before asking
        from robotd.persist.transfer import check_stdout_for_tables, check_tables_output

        if args.output == "-":
            check_stdout_for_tables()
            output = "-"
        else:
            output = check_tables_output(args.output, force=args.force, stdout_hint=True)
    with _client(args) as client:
        reply = client.request(_request(args))
    if not reply.get("ok"):
        raise ControlError(f"{args.cmd}: {reply.get('error', 'refused')}")
    if output is not None:
        reply = _write_export(reply, output)
    reply = {k: v for k, v in reply.items() if k not in ("ok", "id", "cmd")}
    # With -o - the tables are standard output: the report goes to stderr instead.
    out = sys.stderr if output == "-" else sys.stdout
    if args.json:
        print(json.dumps(reply, sort_keys=True, default=str), file=out)
    else:
        _print_plain(args.cmd, reply, out)
    return 0


def _write_export(reply: dict[str, Any], output: Path | str) -> dict[str, Any]:
    """Check the exported file as a tables file, then write it as ``tables export`` does."""
    from robotd.errors import TableError
    from robotd.persist.format import read_header
    from robotd.persist.transfer import publish_tables, write_tables_stdout

    data = reply.get("file")
    if not isinstance(data, bytes):
        raise TableError("export: the reply holds no tables file")
    header = read_header(data, "the exported tables")
    if output == "-":
        write_tables_stdout(data)
    else:
        publish_tables(data, Path(output), output)
    return {"output": str(output), "bytes": len(data), "generation": header.generation}


def _print_plain(cmd: str, reply: dict[str, Any], out: TextIO) -> None:
    if cmd == "status":
        keys = [k for k in STATUS_KEYS if k in reply]
        keys += sorted(k for k in reply if k not in STATUS_KEYS)
        width = max((len(k) for k in keys), default=0)
        for key in keys:
            value = reply[key]
            text = json.dumps(value, sort_keys=True, default=str) if isinstance(
                value, (dict, list)) else str(value)
            print(f"{key:<{width}}  {text}", file=out)
        return
    if cmd == "export":
        where = "standard output" if reply["output"] == "-" else reply["output"]
        print(f"wrote {where} ({reply['bytes']} bytes, generation {reply['generation']})",
              file=out)
        return
    print(" ".join(f"{k} {v}" for k, v in sorted(reply.items())) or "ok", file=out)
