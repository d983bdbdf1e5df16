"""CURVE keys for the control socket, and the ZAP handler that checks who may connect.

A control socket bound to anything but loopback must be encrypted and must only let in
clients whose public key an operator put in ``ControlConfig.authorized_keys_dir``.

Key files use ZeroMQ's certificate format (what ``zmq.auth.create_certificates`` and CZMQ
write): ``NAME.key`` holds ``public-key = "<40 Z85 chars>"``, ``NAME.key_secret`` also
``secret-key``.  The server's own pair lives in the state directory as ``control.key`` and
``control.key_secret`` (mode 0600), made on first use; clients need ``control.key``.

Why a ZAP handler of our own rather than pyzmq's ``ThreadAuthenticator`` (which 24.0.1 also
has): ours is a REP socket polled from the daemon's tick with the control socket, so there is
no extra thread, its work per tick is bounded, and a key directory is read once (and again
on :meth:`ZapHandler.reload`), never per connection attempt.  Without any ZAP handler a CURVE
server accepts *every* client that knows its public key, so the handler is bound before the
control socket is.
"""

from __future__ import annotations

import datetime
import logging
import os
import stat
from pathlib import Path
from typing import Any

import zmq
from zmq.utils import z85

from robotd.errors import RobotdError
from robotd.records import record

log = logging.getLogger(__name__)

SERVER_KEY_NAME = "control"
ZAP_ENDPOINT = "inproc://zeromq.zap.01"  # fixed by the ZAP specification (RFC 27)
ZAP_DOMAIN = b"robotd"
_Z85_KEY_CHARS = 40
_ZAP_PER_POLL = 8  # handshakes answered per poll at most: a connection storm stays bounded
_LOGGED_MAX = 1000  # refused keys remembered for logging once each


class CurveError(RobotdError):
    """A key file is missing, malformed or too widely readable, or keys are needed but absent."""


@record(frozen=True)
class KeyPair:
    """A CURVE key pair, both halves Z85-encoded (40 ASCII bytes each)."""

    public: bytes
    secret: bytes


def _check_z85_key(raw: bytes, path: Path, what: str) -> bytes:
    if len(raw) != _Z85_KEY_CHARS:
        raise CurveError(f"{path}: the {what} is not a 40-character Z85 key")
    try:
        z85.decode(raw)
    except (ValueError, KeyError, IndexError, TypeError):
        raise CurveError(f"{path}: the {what} is not valid Z85") from None
    return raw


def read_key_file(path: str | os.PathLike[str]) -> tuple[bytes, bytes | None]:
    """(public, secret or None) from a ZeroMQ certificate file; bad files raise CurveError."""
    path = Path(path)
    try:
        text = path.read_bytes()
    except OSError as exc:
        raise CurveError(f"{path}: cannot read the key file: {exc.strerror or exc}") from None
    public: bytes | None = None
    secret: bytes | None = None
    for line in text.splitlines():
        name, eq, value = line.strip().partition(b"=")
        if not eq or name.startswith(b"#"):
            continue
        key = value.strip().strip(b"'\"")
        if name.strip() == b"public-key":
            public = _check_z85_key(key, path, "public key")
        elif name.strip() == b"secret-key":
            secret = _check_z85_key(key, path, "secret key")
    if public is None:
        raise CurveError(f"{path}: no public-key line (not a ZeroMQ certificate)")
    return public, secret


def write_key_pair(directory: str | os.PathLike[str], name: str) -> tuple[Path, Path]:
    """Make a new key pair as ``NAME.key`` and ``NAME.key_secret`` (0600) in ``directory``.

    Existing files are never overwritten.  Returns (public file, secret file).
    """
    directory = Path(directory)
    public, secret = zmq.curve_keypair()
    stamp = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    public_path = directory / f"{name}.key"
    secret_path = directory / f"{name}.key_secret"
    body = f'metadata\ncurve\n    public-key = "{public.decode()}"\n'
    _write_new(secret_path, f"#   ZeroMQ CURVE **Secret** Certificate (robotd, {stamp})\n"
               "#   DO NOT PROVIDE THIS FILE TO OTHER USERS nor change its permissions.\n\n"
               + body + f'    secret-key = "{secret.decode()}"\n', mode=0o600)
    _write_new(public_path, f"#   ZeroMQ CURVE Public Certificate (robotd, {stamp})\n\n"
               + body, mode=0o644)
    return public_path, secret_path


def _write_new(path: Path, text: str, *, mode: int) -> None:
    # O_EXCL: never replace a key someone relies on; the mode is set at creation, so the
    # secret is never readable by others, not even for a moment.
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, mode)
    except OSError as exc:
        raise CurveError(f"{path}: cannot create the key file: {exc.strerror or exc}") from None
    with os.fdopen(fd, "w", encoding="ascii") as out:
        out.write(text)
        out.flush()
        os.fsync(out.fileno())


def load_key_pair(secret_path: str | os.PathLike[str]) -> KeyPair:
    """A key pair from a ``.key_secret`` file, refused if group or others may read it."""
    secret_path = Path(secret_path)
    public, secret = read_key_file(secret_path)
    if secret is None:
        raise CurveError(f"{secret_path}: no secret-key line")
    mode = secret_path.stat().st_mode
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise CurveError(f"{secret_path}: the secret key is readable by others "
                         f"(mode {stat.S_IMODE(mode):04o}); chmod 600 it")
    return KeyPair(public, secret)


def server_key_pair(state_dir: str | os.PathLike[str]) -> KeyPair:
    """The control server's key pair in ``state_dir``, made there on first use."""
    state_dir = Path(state_dir)
    secret_path = state_dir / f"{SERVER_KEY_NAME}.key_secret"
    if not secret_path.exists():
        try:
            state_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise CurveError(f"{state_dir}: cannot create the state directory: "
                             f"{exc.strerror or exc}") from None
        write_key_pair(state_dir, SERVER_KEY_NAME)
        log.info("made the control socket's CURVE key pair in %s", state_dir)
    return load_key_pair(secret_path)


def load_authorized_keys(directory: str | os.PathLike[str]) -> dict[bytes, str]:
    """Public key -> client name (the file's stem) for every ``*.key`` file in ``directory``.

    A missing directory means no clients; a malformed key file is an error (an operator
    should learn at once that the key they just added does not count).
    """
    directory = Path(directory)
    if not directory.is_dir():
        return {}
    keys: dict[bytes, str] = {}
    for path in sorted(directory.glob("*.key")):
        public, _ = read_key_file(path)
        keys[public] = path.stem
    return keys


class ZapHandler:
    """Answers ZeroMQ's authentication requests for one context: CURVE keys we know pass."""

    def __init__(self, context: zmq.Context[Any], authorized: dict[bytes, str]) -> None:
        self._sock: zmq.Socket[bytes] | None = context.socket(zmq.REP)
        self._sock.setsockopt(zmq.LINGER, 0)
        try:
            self._sock.bind(ZAP_ENDPOINT)
        except zmq.ZMQError as exc:
            self._sock.close(0)
            self._sock = None
            raise CurveError(f"cannot start the ZAP handler: {exc.strerror or exc} "
                             "(another authenticator in this ZeroMQ context?)") from None
        self.authorized = dict(authorized)
        self.accepted = 0
        self.denied = 0
        self._denials_logged: set[bytes] = set()

    def poll(self, max_requests: int = _ZAP_PER_POLL) -> int:
        """Answer up to ``max_requests`` waiting handshakes without blocking; returns how many."""
        sock = self._sock
        handled = 0
        while sock is not None and handled < max_requests:
            try:
                frames = sock.recv_multipart(zmq.NOBLOCK)
            except zmq.Again:
                break
            handled += 1
            sock.send_multipart(self._answer(frames))
        return handled

    def _answer(self, frames: list[bytes]) -> list[bytes]:
        # RFC 27: version, request id, domain, address, identity, mechanism, credentials...
        if len(frames) < 6 or frames[0] != b"1.0":
            request_id = frames[1] if len(frames) > 1 else b""
            return [b"1.0", request_id, b"500", b"malformed ZAP request", b"", b""]
        request_id, domain, address, mechanism = frames[1], frames[2], frames[3], frames[5]
        client_key = b""
        if mechanism == b"CURVE" and len(frames) >= 7 and len(frames[6]) == 32:
            client_key = z85.encode(frames[6])
            name = self.authorized.get(client_key)
            if name is not None and domain == ZAP_DOMAIN:
                self.accepted += 1
                log.info("control: client %r connected from %s", name,
                         address.decode(errors="replace"))
                return [b"1.0", request_id, b"200", b"OK", name.encode(), b""]
        self.denied += 1
        # A refused client reconnects every 100 ms: log each key once, not ten times a second.
        if client_key not in self._denials_logged and len(self._denials_logged) < _LOGGED_MAX:
            self._denials_logged.add(client_key)
            log.warning("control: refused a %s client from %s (key %s not authorised)",
                        mechanism.decode(errors="replace"), address.decode(errors="replace"),
                        client_key.decode() or "none")
        return [b"1.0", request_id, b"400", b"client key not authorised", b"", b""]

    def close(self) -> None:
        """Unbind the handler.  Idempotent."""
        sock, self._sock = self._sock, None
        if sock is not None:
            sock.close(0)
