"""ZeroMQ endpoints: validation, loopback detection and binding, written once.

The telemetry publisher, the control server and the watch/record/replay clients all take
endpoints from users (a config file, a command line); a typo there must be one clear line,
not a ``zmq.error.ZMQError: Invalid argument`` from deep inside a bind.  This module checks
an endpoint's shape before ZeroMQ sees it, and turns ZeroMQ's own refusals into one line too.
"""

from __future__ import annotations

import contextlib
import ipaddress
import os
import stat

import zmq

from robotd.errors import RobotdError

SCHEMES = ("tcp", "ipc", "inproc")
#: a peer that has not finished ZeroMQ's greeting (and CURVE's) by then is dropped: idle TCP
#: connections otherwise hold a file descriptor each for ZeroMQ's default 30 s, and a local
#: process opening a thousand of them would starve the daemon of descriptors
HANDSHAKE_IVL_MS = 3000
_MAX_PORT = 65535


class EndpointError(RobotdError):
    """An endpoint is malformed, or ZeroMQ could not bind or connect it."""


def check_endpoint(endpoint: str, *, bind: bool) -> str:
    """Return ``endpoint`` if it is a usable ZeroMQ endpoint, else raise :class:`EndpointError`.

    ``tcp://HOST:PORT`` (``PORT`` may be ``*`` for an ephemeral port when binding, and
    ``HOST`` may be ``*`` to bind every interface), ``ipc://PATH`` and ``inproc://NAME``.
    """
    if not isinstance(endpoint, str) or not endpoint.isprintable():
        raise EndpointError(f"bad endpoint {endpoint!r}: not a printable string")
    scheme, sep, rest = endpoint.partition("://")
    if not sep or scheme not in SCHEMES:
        raise EndpointError(f"bad endpoint {endpoint!r}: expected tcp://HOST:PORT, "
                            "ipc://PATH or inproc://NAME")
    if not rest:
        raise EndpointError(f"bad endpoint {endpoint!r}: nothing after {scheme}://")
    if scheme != "tcp":
        return endpoint
    host, colon, port = rest.rpartition(":")
    if not colon or not host:
        raise EndpointError(f"bad endpoint {endpoint!r}: expected tcp://HOST:PORT")
    if port == "*":
        if not bind:
            raise EndpointError(f"bad endpoint {endpoint!r}: a port of * only works for bind")
    elif not port.isdigit() or not 1 <= int(port) <= _MAX_PORT:
        raise EndpointError(f"bad endpoint {endpoint!r}: port {port!r} is not in 1..65535")
    if host == "*" and not bind:
        raise EndpointError(f"bad endpoint {endpoint!r}: connect needs a host, not *")
    return endpoint


def _tcp_host(endpoint: str) -> str:
    host = endpoint.partition("://")[2].rpartition(":")[0]
    return host[1:-1] if host.startswith("[") and host.endswith("]") else host


def is_loopback(endpoint: str) -> bool:
    """Whether binding ``endpoint`` is reachable from this machine only.

    ``ipc://`` and ``inproc://`` are local by nature (file permissions guard ``ipc``).  For
    ``tcp`` only a literal loopback address or ``localhost`` count; ``*``, ``0.0.0.0``, an
    interface name or any other host is treated as reachable from the network.
    """
    scheme = endpoint.partition("://")[0]
    if scheme in ("ipc", "inproc"):
        return True
    host = _tcp_host(endpoint)
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # an interface name or a host name: it may well face the network


def is_ipv6(endpoint: str) -> bool:
    """Whether a tcp endpoint names an IPv6 address (ZeroMQ needs the IPV6 option then)."""
    return endpoint.startswith("tcp://[")


def zmq_error_text(exc: zmq.ZMQError) -> str:
    """ZeroMQ's message for an error, without pyzmq's class name."""
    return exc.strerror or str(exc)


def bind_socket(sock: zmq.Socket[bytes], endpoint: str, what: str) -> str:
    """Bind ``sock`` and return the endpoint actually bound (the port of ``*`` filled in)."""
    check_endpoint(endpoint, bind=True)
    if is_ipv6(endpoint):
        sock.setsockopt(zmq.IPV6, 1)
    try:
        sock.bind(endpoint)
    except zmq.ZMQError as exc:
        raise EndpointError(f"cannot bind the {what} to {endpoint}: "
                            f"{zmq_error_text(exc)}") from None
    return last_endpoint(sock)


def connect_socket(sock: zmq.Socket[bytes], endpoint: str) -> None:
    """Connect ``sock`` to a checked endpoint; a refusal becomes :class:`EndpointError`."""
    check_endpoint(endpoint, bind=False)
    if is_ipv6(endpoint):
        sock.setsockopt(zmq.IPV6, 1)
    try:
        sock.connect(endpoint)
    except zmq.ZMQError as exc:
        raise EndpointError(f"cannot connect to {endpoint}: {zmq_error_text(exc)}") from None


def last_endpoint(sock: zmq.Socket[bytes]) -> str:
    """The socket's last bound endpoint, as ZeroMQ reports it."""
    raw = sock.getsockopt(zmq.LAST_ENDPOINT)
    text = raw.decode("utf-8", "replace") if isinstance(raw, bytes) else str(raw)
    return text.rstrip("\x00")


class IpcFile:
    """The socket file a bound ``ipc://`` endpoint made, to remove when the socket closes.

    libzmq (4.2 and later) leaves the file behind on close, and for ``ipc://*`` the folder
    it made for it: whoever binds removes them, before closing the socket (connections made
    stay up).  The file's device and inode are kept from the bind, so that a file some other
    process has since bound at the same path (libzmq replaces an existing one) is left alone.
    """

    def __init__(self, path: str, device: int, inode: int, *, folder: str | None = None
                 ) -> None:
        self.path = path
        self._identity = (device, inode)
        self._folder = folder  # libzmq's own folder for a wildcard endpoint

    @classmethod
    def of(cls, bound: str, requested: str = "") -> IpcFile | None:
        """The file of an endpoint as bound (:func:`bind_socket`'s result); None if not ipc.

        ``requested`` is the endpoint as given: for ``ipc://*`` the file's folder is
        libzmq's, made for it, and goes with it.
        """
        scheme, _, path = bound.partition("://")
        if scheme != "ipc" or not path or path.startswith("@"):  # "@": the abstract namespace
            return None
        try:
            info = os.stat(path)
        except OSError:
            return None
        if not stat.S_ISSOCK(info.st_mode):
            return None
        folder = os.path.dirname(path) if requested == "ipc://*" else None
        return cls(path, info.st_dev, info.st_ino, folder=folder)

    def remove(self) -> bool:
        """Unlink the file if it is still the one bound; True if it was removed."""
        try:
            info = os.stat(self.path)
            if (info.st_dev, info.st_ino) != self._identity:
                return False  # bound again since, by someone else: theirs now
            os.unlink(self.path)
        except OSError:
            return False  # gone already, or not ours to remove
        if self._folder is not None:
            with contextlib.suppress(OSError):  # not empty: something else is in it
                os.rmdir(self._folder)
        return True
