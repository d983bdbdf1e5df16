"""The control socket's client: one request, one reply, and a deadline on every wait.

Used by tests and tools (``robotd.control.request``); see ``docs/control.md``.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import msgpack
import zmq

from robotd.errors import RobotdError
from robotd.zmq_util import check_endpoint, connect_socket

if TYPE_CHECKING:  # robotd.curve only for a CURVE server (the daemon imports this module)
    from robotd.curve import KeyPair


class ControlError(RobotdError):
    """The control socket could not start, or a control request failed."""


class ControlClient:
    """A client of the control socket that never hangs: every request has a deadline.

    A DEALER socket; after a time-out it is replaced (with LINGER 0), so a request that
    never reached the daemon cannot be delivered late.  For a CURVE server give its
    ``server_public_key``; without ``client_keys`` an ephemeral key pair is used (which the
    server will refuse unless it was authorised, useful for tests).
    """

    def __init__(self, endpoint: str, *, timeout_s: float = 2.0,
                 server_public_key: bytes | None = None, client_keys: KeyPair | None = None,
                 context: zmq.Context[Any] | None = None) -> None:
        self.endpoint = check_endpoint(endpoint, bind=False)
        if timeout_s <= 0:
            raise ValueError(f"timeout_s must be positive, got {timeout_s}")
        self.timeout_s = float(timeout_s)
        self._server_key = server_public_key
        if server_public_key is not None and client_keys is None:
            from robotd.curve import KeyPair

            public, secret = zmq.curve_keypair()
            client_keys = KeyPair(public, secret)
        self._client_keys = client_keys
        self._own_context = context is None
        self._context: zmq.Context[Any] | None = context or zmq.Context(io_threads=1)
        self._sock: zmq.Socket[bytes] | None = None
        self._ids = itertools.count(1)
        self._packer = msgpack.Packer(use_bin_type=True)

    def _socket(self) -> zmq.Socket[bytes]:
        if self._sock is None:
            if self._context is None:
                raise RuntimeError("control client was closed")
            sock = self._context.socket(zmq.DEALER)
            sock.setsockopt(zmq.LINGER, 0)
            if self._server_key is not None and self._client_keys is not None:
                sock.setsockopt(zmq.CURVE_SERVERKEY, self._server_key)
                sock.setsockopt(zmq.CURVE_PUBLICKEY, self._client_keys.public)
                sock.setsockopt(zmq.CURVE_SECRETKEY, self._client_keys.secret)
            try:
                connect_socket(sock, self.endpoint)
            except RobotdError:
                sock.close(0)
                raise
            self._sock = sock
        return self._sock

    def request(self, message: Mapping[str, Any], *,
                timeout_s: float | None = None) -> dict[str, Any]:
        """Send one request map and return the reply map (``ok`` false is returned too)."""
        timeout_s = self.timeout_s if timeout_s is None else timeout_s
        request_id = next(self._ids)
        try:
            data = self._packer.pack({**message, "id": request_id})
        except (TypeError, ValueError, OverflowError) as exc:
            raise ControlError(f"request is not plain data: {exc}") from None
        return self.request_raw([b"", data], request_id=request_id, timeout_s=timeout_s)

    def request_raw(self, frames: list[bytes], *, request_id: object = None,
                    timeout_s: float | None = None) -> dict[str, Any]:
        """Send raw frames and wait for a reply (with ``request_id``, that request's reply)."""
        timeout_s = self.timeout_s if timeout_s is None else timeout_s
        sock = self._socket()
        poller = zmq.Poller()
        poller.register(sock, zmq.POLLIN | zmq.POLLOUT)
        deadline_s = time.monotonic() + timeout_s
        sent = False
        while (left_s := deadline_s - time.monotonic()) > 0:
            events = dict(poller.poll(max(1, int(left_s * 1000))))
            if not sent and events.get(sock, 0) & zmq.POLLOUT:
                sock.send_multipart(frames, zmq.NOBLOCK)
                sent = True
                poller.modify(sock, zmq.POLLIN)
            elif sent and events.get(sock, 0) & zmq.POLLIN:
                reply = _decode_reply(sock.recv_multipart(zmq.NOBLOCK), self.endpoint)
                if request_id is None or reply.get("id") == request_id:
                    return reply
        self._reset()
        raise ControlError(f"no reply from {self.endpoint} within {timeout_s:g} s (is the "
                           "daemon running there, and is this client's CURVE key authorised?)")

    def call(self, cmd: str, **fields: Any) -> dict[str, Any]:
        """Run ``cmd`` and return its reply; a reply with ``ok`` false raises ControlError."""
        reply = self.request({"cmd": cmd, **fields})
        if not reply.get("ok"):
            raise ControlError(f"{cmd}: {reply.get('error', 'failed')}")
        return reply

    def _reset(self) -> None:
        if self._sock is not None:
            self._sock.close(0)
            self._sock = None

    def close(self) -> None:
        """Close the socket (and the context if this client made it).  Idempotent."""
        self._reset()
        if self._own_context and self._context is not None:
            self._context.term()
        self._context = None

    def __enter__(self) -> ControlClient:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


def _decode_reply(frames: list[bytes], endpoint: str) -> dict[str, Any]:
    body = frames[1:] if len(frames) > 1 and frames[0] == b"" else frames
    try:
        reply = msgpack.unpackb(body[-1], raw=False) if body else None
    except Exception as exc:
        raise ControlError(f"{endpoint} sent a reply that is not msgpack: {exc}") from None
    if not isinstance(reply, dict):
        raise ControlError(f"{endpoint} sent a reply that is not a map")
    return reply


def request(endpoint: str, message: Mapping[str, Any], timeout_s: float = 2.0, *,
            server_public_key: bytes | None = None,
            client_keys: KeyPair | None = None) -> dict[str, Any]:
    """One request to the control socket at ``endpoint``; returns the reply map."""
    with ControlClient(endpoint, timeout_s=timeout_s, server_public_key=server_public_key,
                       client_keys=client_keys) as client:
        return client.request(message)
