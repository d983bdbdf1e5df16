"""The control socket: msgpack requests in, msgpack replies out, polled once per tick.

A ROUTER socket (default ``tcp://127.0.0.1:5556``) that the daemon polls with zero timeout
once per tick; :meth:`ControlServer.poll` handles at most a few requests, so a flood of them
costs each tick a bounded amount.  A request is one msgpack map ``{"cmd": NAME, ...}``
(``docs/control.md``), from a REQ socket (with the empty delimiter) or a DEALER (with or
without it); the reply is one map with ``ok`` and, on failure, ``error``.

The server validates and dispatches; what a command *does* is a callback the daemon
registers (``server.register("save", fn)``).  Every malformed request gets an error reply
(random bytes, a non-map, wrong types, unknown commands or fields, a request over
``max_request_bytes``, multipart garbage); a request larger still than ``MAXMSGSIZE``
(4 x ``max_request_bytes``) makes ZeroMQ drop the connection before it is buffered.  Nothing
a client sends raises out of :meth:`~ControlServer.poll`.

Binding anything but loopback turns on CURVE (:mod:`robotd.curve`): no authorised client
keys, no start.
"""

from __future__ import annotations

import collections
import logging
import math
import os
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import msgpack
import zmq

from robotd.control_client import ControlClient, ControlError, request
from robotd.errors import RobotdError
from robotd.records import record
from robotd.zmq_util import HANDSHAKE_IVL_MS, IpcFile, bind_socket, check_endpoint, is_loopback

# Annotations only: the config module is not light, and robotd.curve (with z85 and datetime,
# ~1.5 ms of a start) is imported only for a CURVE socket.
if TYPE_CHECKING:
    from robotd.config import ControlConfig
    from robotd.curve import KeyPair, ZapHandler
    from robotd.telemetry import TelemetryPublisher

__all__ = ["BUILTIN_COMMANDS", "ControlClient", "ControlError", "ControlServer", "Handler",
           "Param", "request"]

log = logging.getLogger(__name__)

Handler = Callable[[dict[str, Any]], Mapping[str, Any] | None]

MAX_REQUESTS_PER_POLL = 4
RCVHWM_REQUESTS = 4  # requests queued per client before ZeroMQ stops reading it
MAX_MESSAGE_FACTOR = 4  # a message over this many times max_request_bytes drops its client
RESERVED_REPLY_KEYS = frozenset(("ok", "error", "cmd", "id"))
_MAX_ID_CHARS = 64
_LOGGED_COMMANDS = frozenset(("pause", "resume", "mode", "save", "export"))  # they change things
#: each of them is logged at info at most once per this many seconds (a client in a loop
#: would write a line per request); the repeats in between are counted into the next line
_LOG_INTERVAL_S = 10.0
_MAX_LOGGED_KEYS = 64
_MAX_CHANGE_LINES = 30  # per _LOG_INTERVAL_S: requests unlike the one before, logged at once


@record(frozen=True)
class Param:
    """One field of a command: its allowed types, optionally a fixed set of values."""

    types: tuple[type, ...]
    choices: tuple[object, ...] | None = None
    required: bool = True


BUILTIN_COMMANDS: dict[str, dict[str, Param]] = {
    "status": {},
    "pause": {},
    "resume": {},
    "mode": {"mode": Param((str,), ("learn", "run"))},
    "save": {},
    "export": {},
    "snapshot": {},
    "help": {},
}


def _error(message: str, **extra: Any) -> dict[str, Any]:
    return {"ok": False, "error": message, **extra}


def _type_names(types: tuple[type, ...]) -> str:
    return " or ".join("an integer" if t is int else f"a {t.__name__}" for t in types)


class ControlServer:
    """The daemon's control socket.

    ``__init__`` stores settings; :meth:`open` binds (and, off loopback, sets up CURVE);
    :meth:`poll` serves.  ``curve`` forces CURVE on (True) or lets the endpoint decide (None);
    it can never be forced off for a non-loopback bind.
    """

    def __init__(self, config: ControlConfig, *, state_dir: str | os.PathLike[str],
                 telemetry: TelemetryPublisher | None = None,
                 context: zmq.Context[Any] | None = None, curve: bool | None = None,
                 max_requests_per_poll: int = MAX_REQUESTS_PER_POLL) -> None:
        self.config = config
        self.state_dir = Path(state_dir)
        self._telemetry = telemetry
        self._context = context
        self._own_context = context is None
        self._curve_wanted = curve
        self._max_per_poll = max(1, int(max_requests_per_poll))
        self._params: dict[str, dict[str, Param]] = {k: dict(v)
                                                     for k, v in BUILTIN_COMMANDS.items()}
        self._handlers: dict[str, Handler] = {"help": self._help}
        self._logged: dict[str, tuple[float, int]] = {}  # request -> (last info, repeats)
        self._last_logged_key = ""  # the last request of a logged command
        self._change_lines: collections.deque[float] = collections.deque(
            maxlen=_MAX_CHANGE_LINES)
        if telemetry is not None:
            self._handlers["snapshot"] = self._snapshot
        self._sock: zmq.Socket[bytes] | None = None
        self._zap: ZapHandler | None = None
        self._closed = False
        self._endpoint = ""
        self._ipc_file: IpcFile | None = None  # an ipc:// endpoint's file, removed on close
        self._server_keys: KeyPair | None = None
        self._packer = msgpack.Packer(use_bin_type=True)
        self.requests = 0
        self.errors = 0
        self.replies_dropped = 0

    # --- setup ------------------------------------------------------------------------------

    def register(self, cmd: str, handler: Handler, *,
                 params: Mapping[str, Param] | None = None) -> None:
        """Serve ``cmd`` with ``handler(fields) -> reply fields``.

        A built-in command keeps its own fields (``mode`` takes ``mode``); a new command
        takes the ``params`` given (none by default).  The handler gets the validated fields
        only; it fails with a clear ``{"ok": false, "error": ...}`` by raising a RobotdError
        or by returning ``{"ok": False, "error": ...}`` itself.
        """
        if not cmd or not cmd.isidentifier():
            raise ValueError(f"command name {cmd!r} is not an identifier")
        if cmd not in BUILTIN_COMMANDS:
            self._params[cmd] = dict(params or {})
        elif params is not None:
            raise ValueError(f"built-in command {cmd!r} has fixed fields")
        self._handlers[cmd] = handler

    def open(self) -> str:
        """Bind the socket; returns the bound endpoint (an ephemeral port filled in)."""
        if self._sock is not None:
            return self._endpoint
        if self._closed:
            raise RuntimeError("control server was closed")
        endpoint = check_endpoint(self.config.endpoint, bind=True)
        curve = self._curve_wanted or not is_loopback(endpoint)
        authorized: dict[bytes, str] = {}
        if curve:
            from robotd.curve import load_authorized_keys, server_key_pair

            authorized = load_authorized_keys(self.config.authorized_keys_dir)
            if not authorized:
                raise ControlError(
                    f"control endpoint {endpoint} needs CURVE (it is not loopback) but "
                    f"{self.config.authorized_keys_dir} holds no client keys (*.key); add "
                    "one, or bind tcp://127.0.0.1")
            self._server_keys = server_key_pair(self.state_dir)
        if self._context is None:
            self._context = zmq.Context(io_threads=1)
        try:
            if curve:
                from robotd.curve import ZapHandler

                self._zap = ZapHandler(self._context, authorized)
            self._sock = self._make_socket(endpoint)
        except RobotdError:
            self.close()
            raise
        log.info("control socket on %s%s", self._endpoint, " (CURVE)" if curve else "")
        return self._endpoint

    def _make_socket(self, endpoint: str) -> zmq.Socket[bytes]:
        assert self._context is not None
        sock: zmq.Socket[bytes] = self._context.socket(zmq.ROUTER)
        sock.setsockopt(zmq.LINGER, 0)
        sock.setsockopt(zmq.HANDSHAKE_IVL, HANDSHAKE_IVL_MS)
        # Replies waiting for one client: a DEALER that asks for exports and never reads must
        # not make the daemon hold a hundred copies of the tables (50 MB at 10k LTM edges);
        # past this the ROUTER drops that client's replies.  Not lower: ZeroMQ learns that
        # replies were taken only every ~1 ms, and a poll may send MAX_REQUESTS_PER_POLL to
        # one client (at 4, quick REQ clients lost replies).
        sock.setsockopt(zmq.SNDHWM, 4 * MAX_REQUESTS_PER_POLL)
        # What one client can make the daemon hold: RCVHWM requests of at most MAXMSGSIZE
        # (1 MiB at the default 64 KiB limit); past the HWM ZeroMQ stops reading that
        # connection, and the client's own queue fills instead.  (At 100 and 16 x the limit,
        # four clients flooding 1 MB requests took the daemon from 67 to 457 MB.)
        sock.setsockopt(zmq.RCVHWM, RCVHWM_REQUESTS)
        # Over this ZeroMQ drops the connection before buffering the message.  Up to it, an
        # over-long request still gets a readable error.
        sock.setsockopt(zmq.MAXMSGSIZE, MAX_MESSAGE_FACTOR * self.config.max_request_bytes)
        if self._server_keys is not None:
            from robotd.curve import ZAP_DOMAIN

            sock.setsockopt(zmq.CURVE_SERVER, 1)
            sock.setsockopt(zmq.CURVE_SECRETKEY, self._server_keys.secret)
            sock.setsockopt(zmq.CURVE_PUBLICKEY, self._server_keys.public)
            sock.setsockopt(zmq.ZAP_DOMAIN, ZAP_DOMAIN)
        try:
            self._endpoint = bind_socket(sock, endpoint, "control socket")
        except RobotdError:
            sock.close(0)
            raise
        self._ipc_file = IpcFile.of(self._endpoint, endpoint)
        return sock

    @property
    def endpoint(self) -> str:
        """The endpoint bound by :meth:`open`, "" before."""
        return self._endpoint

    @property
    def curve(self) -> bool:
        """Whether the socket uses CURVE encryption and client keys."""
        return self._server_keys is not None

    @property
    def server_public_key(self) -> bytes | None:
        """The server's Z85 public key, which clients need (None without CURVE)."""
        return self._server_keys.public if self._server_keys is not None else None

    def reload_authorized_keys(self) -> int:
        """Read the client key folder again (e.g. on SIGHUP); returns how many keys count."""
        if self._zap is None:
            return 0
        from robotd.curve import load_authorized_keys

        self._zap.authorized = load_authorized_keys(self.config.authorized_keys_dir)
        return len(self._zap.authorized)

    def close(self) -> None:
        """Close the socket and the ZAP handler.  Idempotent."""
        self._closed = True
        sock, self._sock = self._sock, None
        if self._ipc_file is not None:
            self._ipc_file.remove()
            self._ipc_file = None
        if sock is not None:
            sock.close(0)
        if self._zap is not None:
            self._zap.close()
            self._zap = None
        if self._own_context and self._context is not None:
            self._context.term()
            self._context = None

    def __enter__(self) -> ControlServer:
        self.open()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # --- serving ------------------------------------------------------------------------------

    def poll(self, max_requests: int | None = None) -> int:
        """Serve waiting requests without blocking (at most a few); returns how many."""
        sock = self._sock
        if sock is None:
            return 0
        if self._zap is not None:
            self._zap.poll()
        limit = self._max_per_poll if max_requests is None else max_requests
        handled = 0
        while handled < limit:
            try:
                frames = sock.recv_multipart(zmq.NOBLOCK, copy=False)
            except zmq.Again:
                break
            handled += 1
            self.requests += 1
            reply = self._serve(frames)
            try:
                sock.send_multipart(reply, zmq.NOBLOCK)
            except zmq.ZMQError:  # the client's queue is full or it went away: drop it
                self.replies_dropped += 1
        return handled

    def _serve(self, frames: list[zmq.Frame]) -> list[bytes]:
        identity = frames[0].bytes
        rest = frames[1:]
        if len(rest) >= 2 and len(rest[0]) == 0:  # a REQ client: mirror its empty delimiter
            envelope, body = [identity, b""], rest[1:]
        else:
            envelope, body = [identity], rest
        # A refusal echoes the request's id where it can be read cheaply (4x the size limit).
        echo_limit = 4 * self.config.max_request_bytes
        if len(body) != 1:
            reply = _error(f"a request is one msgpack frame, got {len(body)}",
                           **_echo(body[0].bytes if body else b"", echo_limit))
        elif len(body[0]) > self.config.max_request_bytes:
            reply = _error(f"request of {len(body[0])} bytes is over the limit of "
                           f"{self.config.max_request_bytes}",
                           **_echo(body[0].bytes, echo_limit))
        else:
            reply = self._dispatch(body[0].bytes, _user_id(body[0]))
        if not reply.get("ok"):
            self.errors += 1
        return [*envelope, self._pack(reply)]

    def _pack(self, reply: dict[str, Any]) -> bytes:
        try:
            return cast(bytes, self._packer.pack(reply))
        except (TypeError, ValueError, OverflowError) as exc:
            log.error("control: reply to %r is not plain data: %s", reply.get("cmd"), exc)
            self.errors += 1
            fallback = _error(f"internal error: the reply of {reply.get('cmd')!r} "
                              "could not be encoded")
            if "id" in reply:
                fallback["id"] = reply["id"]
            return cast(bytes, self._packer.pack(fallback))

    def _dispatch(self, raw: bytes, user: str) -> dict[str, Any]:
        try:
            # Any key type: ``{1: 2}`` is msgpack, only not a request ("'cmd' missing").
            request = msgpack.unpackb(raw, raw=False, strict_map_key=False)
        except Exception as exc:  # msgpack raises many types, RecursionError on deep nesting
            return _error(f"request is not msgpack ({type(exc).__name__})")
        if not isinstance(request, dict):
            return _error(f"request must be a map, got {type(request).__name__}")
        extra: dict[str, Any] = {}
        request_id = request.get("id")
        if request_id is not None:
            if not _valid_id(request_id):
                cmd_named = request.get("cmd")
                named = {"cmd": cmd_named[:40]} if isinstance(cmd_named, str) else {}
                return _error("'id' must be an integer or a short string", **named)
            extra["id"] = request_id
        cmd = request.get("cmd")
        if not isinstance(cmd, str):
            what = "missing" if cmd is None else "must be a string"
            return _error(f"'cmd' {what}", **extra)
        spec = self._params.get(cmd)
        if spec is None:
            known = ", ".join(sorted(self._params))
            return _error(f"unknown command {cmd[:40]!r} (known: {known})", cmd=cmd[:40],
                          **extra)
        extra["cmd"] = cmd
        problem = _check_fields(cmd, spec, request)
        if problem:
            return _error(problem, **extra)
        handler = self._handlers.get(cmd)
        if handler is None:
            return _error(f"{cmd!r} is not available on this robot", **extra)
        fields = {name: request[name] for name in spec if name in request}
        self._log_request(cmd, fields, user)
        try:
            result = handler(fields)
        except RobotdError as exc:
            return _error(str(exc), **extra)
        except Exception as exc:  # a handler bug must not stop the daemon
            log.exception("control: handler of %r failed", cmd)
            return _error(f"internal error in {cmd!r}: {type(exc).__name__}: {exc}", **extra)
        if result and result.get("ok") is False:  # a handler may also answer a failure
            return _error(str(result.get("error") or f"{cmd} failed"), **extra)
        reply: dict[str, Any] = {"ok": True}
        if result:
            reply.update((k, v) for k, v in result.items() if k not in RESERVED_REPLY_KEYS)
        reply.update(extra)
        return reply

    def _log_request(self, cmd: str, fields: dict[str, Any], user: str | None) -> None:
        level, repeats = logging.DEBUG, 0
        if cmd in _LOGGED_COMMANDS:
            # A request unlike the one before it is a change ("mode run", "mode learn",
            # "mode run") and is logged at once, so the journal ends in the robot's state
            # (up to _MAX_CHANGE_LINES an interval: a client flipping the mode in a loop
            # cannot flood it); the same request in a loop is one line per interval.
            key = f"{cmd} {sorted(fields.items())!r:.200}"
            if key not in self._logged and len(self._logged) >= _MAX_LOGGED_KEYS:
                self._logged.clear()  # a client sending ever new fields: forget, stay bounded
            now_s = time.monotonic()
            last_s, repeats = self._logged.get(key, (-math.inf, 0))
            changed, self._last_logged_key = key != self._last_logged_key, key
            lines = self._change_lines
            if changed and (len(lines) < _MAX_CHANGE_LINES
                            or now_s - lines[0] >= _LOG_INTERVAL_S):
                lines.append(now_s)
                last_s = -math.inf
            if now_s - last_s >= _LOG_INTERVAL_S:
                level = logging.INFO
                self._logged[key] = (now_s, 0)
            else:
                self._logged[key] = (last_s, repeats + 1)
                repeats = 0
        if log.isEnabledFor(level):
            log.log(level, "control: %s%s%s%s", cmd, f" {fields}" if fields else "",
                    f" (from {user})" if user else "",
                    f" (and {repeats} more since it was last logged)" if repeats else "")

    def _help(self, fields: dict[str, Any]) -> dict[str, Any]:
        return {"commands": sorted(self._handlers)}

    def _snapshot(self, fields: dict[str, Any]) -> dict[str, Any]:
        assert self._telemetry is not None
        return {"robot": self._telemetry.robot_id, "topics": self._telemetry.snapshot()}

    @property
    def stats(self) -> dict[str, int]:
        """Requests served, error replies, replies dropped, and CURVE handshakes refused."""
        return {"requests": self.requests, "errors": self.errors,
                "replies_dropped": self.replies_dropped,
                "clients_refused": self._zap.denied if self._zap is not None else 0}


def _valid_id(value: object) -> bool:
    return not isinstance(value, bool) and (
        isinstance(value, int) or (isinstance(value, str) and len(value) <= _MAX_ID_CHARS))


def _echo(raw: bytes, limit: int) -> dict[str, Any]:
    """The ``id`` and ``cmd`` of a request refused before it was read, where they can be read.

    A client that matches replies to requests by ``id`` must get even those refusals back;
    a request over ``limit`` bytes is not decoded (that would cost the tick too much).
    """
    if len(raw) > limit:
        return {}
    try:
        request = msgpack.unpackb(raw, raw=False, strict_map_key=False)
    except Exception:  # not msgpack at all: nothing to echo
        return {}
    if not isinstance(request, dict):
        return {}
    echo: dict[str, Any] = {}
    if _valid_id(request.get("id")):
        echo["id"] = request["id"]
    if isinstance(request.get("cmd"), str):
        echo["cmd"] = request["cmd"][:40]
    return echo


def _user_id(frame: zmq.Frame) -> str:
    """The ZAP user id of the sender (its key file's name), "" without CURVE."""
    try:
        return str(frame.get("User-Id"))
    except zmq.ZMQError:
        return ""


def _check_fields(cmd: str, spec: Mapping[str, Param], request: Mapping[Any, Any]) -> str:
    unknown = sorted(str(k)[:40] for k in request if k not in spec and k not in ("cmd", "id"))
    if unknown:
        return f"unknown field(s) {', '.join(unknown)} for {cmd!r}"
    for name, param in spec.items():
        if name not in request:
            if param.required:
                return f"{cmd!r} needs {name!r}"
            continue
        value = request[name]
        if (isinstance(value, bool) and bool not in param.types) or not isinstance(
                value, param.types):
            return f"{cmd!r}: {name!r} must be {_type_names(param.types)}"
        if param.choices is not None and value not in param.choices:
            choices = ", ".join(repr(c) for c in param.choices)
            return f"{cmd!r}: {name!r} must be one of {choices}"
    return ""
