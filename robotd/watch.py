"""``robotd watch``, ``robotd record`` and ``robotd replay``: the telemetry clients.

One SUB socket connects to every endpoint given (a fleet on one screen).  ``watch`` shows a
live table on a terminal (redrawn in place) and one line per message otherwise, or one JSON
object per message with ``--json`` (:mod:`robotd.watch_view`).  ``record`` writes messages
as received to a recording (:mod:`robotd.telemetry_record`); ``replay`` prints one, or
re-publishes it on a PUB endpoint with the original timing.

Ctrl-C (and SIGTERM for ``record``) ends a command cleanly: a recording is flushed and
synced before exit.  These modules import ZeroMQ and msgpack only, so ``robotd watch``
starts fast on the robot itself.
"""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
import time
from collections.abc import Iterator
from types import FrameType
from typing import Any, TextIO

import zmq

from robotd.errors import RobotdError, UsageError
from robotd.telemetry import TelemetryError, decode_payload
from robotd.telemetry_record import RecordingReader, RecordingWriter
from robotd.telemetry_schema import TOPICS
from robotd.watch_view import FleetView, json_line, plain_line
from robotd.zmq_util import IpcFile, bind_socket, connect_socket

DEFAULT_ENDPOINT = "tcp://127.0.0.1:5555"
POLL_SLICE_S = 0.2  # how often an idle loop wakes (redraws, checks deadlines, sees Ctrl-C)
REDRAW_EVERY_S = 0.25
FLUSH_EVERY_S = 1.0  # a recording killed hard loses at most this much
SUBSCRIBER_WAIT_NOTE_S = 1.0


class WatchTimeoutError(RobotdError):
    """No telemetry arrived within ``--timeout``."""

    exit_code = 1


class _TerminatedError(BaseException):
    """SIGTERM during ``record``: end like Ctrl-C (a BaseException, as KeyboardInterrupt)."""


def _positive(value: float | None, option: str) -> None:
    if value is not None and not value > 0:
        raise UsageError(f"{option} must be positive, got {value:g}")


def _topics(requested: list[str] | None) -> list[str]:
    for topic in requested or []:
        if topic not in TOPICS:
            raise UsageError(f"unknown topic {topic!r} (known: {', '.join(TOPICS)})")
    return sorted(set(requested or []))


@contextlib.contextmanager
def _subscriber(endpoints: list[str], topics: list[str]) -> Iterator[zmq.Socket[bytes]]:
    context: zmq.Context[Any] = zmq.Context(io_threads=1)
    sock: zmq.Socket[bytes] = context.socket(zmq.SUB)
    sock.setsockopt(zmq.LINGER, 0)
    sock.setsockopt(zmq.RCVHWM, 10000)
    try:
        for topic in topics or [""]:
            sock.setsockopt(zmq.SUBSCRIBE, topic.encode())
        for endpoint in endpoints:
            connect_socket(sock, endpoint)
        yield sock
    finally:
        sock.close(0)
        context.term()


Received = tuple[float, float, list[bytes]]  # (wall s, monotonic s, frames)


def _receive(sock: zmq.Socket[bytes], *, timeout_s: float | None,
             duration_s: float | None = None) -> Iterator[Received | None]:
    """Messages as they come; ``None`` each idle slice (time to redraw or check a deadline)."""
    start_s = time.monotonic()
    last_s = start_s
    while True:
        now_s = time.monotonic()
        if duration_s is not None and now_s - start_s >= duration_s:
            return
        if timeout_s is not None and now_s - last_s >= timeout_s:
            raise WatchTimeoutError(f"no telemetry for {timeout_s:g} s")
        wait_s = POLL_SLICE_S
        if duration_s is not None:
            wait_s = min(wait_s, start_s + duration_s - now_s)
        if timeout_s is not None:
            wait_s = min(wait_s, last_s + timeout_s - now_s)
        if sock.poll(max(1, int(wait_s * 1000)), zmq.POLLIN):
            while True:  # drain what is queued before the next wait
                try:
                    frames = sock.recv_multipart(zmq.NOBLOCK)
                except zmq.Again:
                    break
                last_s = time.monotonic()
                yield time.time(), last_s, frames
        else:
            yield None


def _decode(frames: list[bytes]) -> tuple[str, dict[str, Any] | None, str | None]:
    topic = frames[0].decode("utf-8", "replace") if frames else ""
    if len(frames) != 2:
        return topic, None, f"expected 2 frames, got {len(frames)}"
    try:
        return topic, decode_payload(frames[1]), None
    except TelemetryError as exc:
        return topic, None, str(exc)


def _write(out: TextIO, text: str) -> None:
    out.write(text + "\n")
    out.flush()


# --- watch ----------------------------------------------------------------------------------


def _endpoints(args: argparse.Namespace) -> list[str]:
    """The endpoints given, and those of the daemons running on the ``--state-dir`` given."""
    from robotd.endpoints_file import endpoint_of

    found = [endpoint_of(d, "telemetry") for d in args.state_dir or ()]
    return [*args.endpoints, *found] or [DEFAULT_ENDPOINT]


def cmd_watch(args: argparse.Namespace) -> int:
    """``robotd watch``: print what the daemons publish (docs/telemetry.md)."""
    endpoints = _endpoints(args)
    topics = _topics(args.topic)
    if args.count is not None and args.count < 1:
        raise UsageError(f"--count must be at least 1, got {args.count}")
    _positive(args.timeout, "--timeout")
    out = sys.stdout
    live = not args.json and out.isatty()
    view = FleetView()
    shown = 0
    last_draw_s = 0.0
    try:
        with _subscriber(endpoints, topics) as sock:
            if live:
                out.write("\x1b[2J")  # clear once; later frames only move the cursor home
            for item in _receive(sock, timeout_s=args.timeout):
                if item is not None:
                    recv_t, mono_s, frames = item
                    topic, message, error = _decode(frames)
                    if topics and topic not in topics:
                        continue  # SUB filters by prefix: "healthy" would pass "health"
                    shown += 1
                    if args.json:
                        _write(out, json_line(topic, recv_t, message, error))
                    elif message is None:
                        view.malformed += 1
                        if not live:
                            _write(out, f"malformed {topic!r} message: {error}")
                    else:
                        view.update(topic, message, mono_s)
                        if not live:
                            _write(out, plain_line(topic, recv_t, message))
                now_s = time.monotonic()
                done = args.count is not None and shown >= args.count
                if live and (done or now_s - last_draw_s >= REDRAW_EVERY_S):
                    out.write("\x1b[H" + view.render(now_s).replace("\n", "\x1b[K\n")
                              + "\x1b[K\x1b[J")
                    out.flush()
                    last_draw_s = now_s
                if done:
                    break
    except KeyboardInterrupt:
        pass
    if live:
        out.write("\n")
    return 0


# --- record ---------------------------------------------------------------------------------


def _raise_stop(signum: int, frame: FrameType | None) -> None:
    raise _TerminatedError


def cmd_record(args: argparse.Namespace) -> int:
    """``robotd record FILE``: keep what the daemons publish (docs/telemetry.md)."""
    endpoints = _endpoints(args)
    if args.count is not None and args.count < 1:
        raise UsageError(f"--count must be at least 1, got {args.count}")
    _positive(args.duration, "--duration")
    previous = None
    with contextlib.suppress(ValueError):  # not the main thread: no signal handler then
        previous = signal.signal(signal.SIGTERM, _raise_stop)
    start_s = time.monotonic()
    try:
        with _subscriber(endpoints, []) as sock, \
                RecordingWriter(args.file, endpoints=endpoints, created_t=time.time(),
                                overwrite=getattr(args, "force", False)) as writer:
            # Ctrl-C or SIGTERM end the recording; the writer's exit flushes and syncs.
            with contextlib.suppress(KeyboardInterrupt, _TerminatedError):
                _record(sock, writer, count=args.count, duration_s=args.duration,
                        start_s=start_s)
            elapsed_s = time.monotonic() - start_s
            print(f"robotd: recorded {writer.count} messages in {elapsed_s:.1f} s to "
                  f"{args.file}", file=sys.stderr)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    return 0


def _record(sock: zmq.Socket[bytes], writer: RecordingWriter, *, count: int | None,
            duration_s: float | None, start_s: float) -> None:
    last_flush_s = start_s
    for item in _receive(sock, timeout_s=None, duration_s=duration_s):
        if item is not None:
            recv_t, mono_s, frames = item
            if len(frames) == 2:
                topic = frames[0].decode("utf-8", "replace")
                writer.write(recv_t, mono_s - start_s, topic, frames[1])
                if count is not None and writer.count >= count:
                    return
        now_s = time.monotonic()
        if now_s - last_flush_s >= FLUSH_EVERY_S:
            writer.flush()
            last_flush_s = now_s


# --- replay ---------------------------------------------------------------------------------


def cmd_replay(args: argparse.Namespace) -> int:
    """``robotd replay FILE [--json] [--publish ENDPOINT --speed X]``."""
    if args.speed is not None and not args.publish:
        raise UsageError("--speed is the time scale of --publish: give --publish ENDPOINT too "
                         "(printing is never paced)")
    speed = 1.0 if args.speed is None else args.speed
    if not speed > 0:
        raise UsageError(f"--speed must be positive, got {speed:g}")
    with RecordingReader(args.file) as reader:
        try:
            if args.publish:
                _republish(reader, args.publish, speed=speed)
            else:
                _print_recording(reader, as_json=args.json)
        except KeyboardInterrupt:
            pass
    return 0


def _print_recording(reader: RecordingReader, *, as_json: bool) -> None:
    out = sys.stdout
    for record in reader:
        topic = record.topic
        try:
            message: dict[str, Any] | None = decode_payload(record.payload)
            error = None
        except TelemetryError as exc:
            message, error = None, str(exc)
        if as_json:
            _write(out, json_line(topic, record.recv_t, message, error))
        elif message is None:
            _write(out, f"malformed {topic!r} message: {error}")
        else:
            _write(out, plain_line(topic, record.recv_t, message))


def _republish(reader: RecordingReader, endpoint: str, *, speed: float) -> None:
    context: zmq.Context[Any] = zmq.Context(io_threads=1)
    # XPUB, not PUB: it sees subscriptions, so replay starts when someone listens instead
    # of sending the first messages to nobody (ZeroMQ's slow-joiner problem).
    sock: zmq.Socket[bytes] = context.socket(zmq.XPUB)
    sock.setsockopt(zmq.LINGER, 2000)  # a tool, not the daemon: let the tail get delivered
    ipc_file: IpcFile | None = None
    try:
        bound = bind_socket(sock, endpoint, "replay socket")
        ipc_file = IpcFile.of(bound, endpoint)
        _wait_for_subscriber(sock, bound)
        start_s = time.monotonic()
        sent = 0
        for record in reader:
            delay_s = start_s + record.rel_s / speed - time.monotonic()
            if delay_s > 0:
                time.sleep(delay_s)
            while sock.poll(0, zmq.POLLIN):  # subscription changes: read and ignore
                sock.recv(zmq.NOBLOCK)
            with contextlib.suppress(zmq.Again):
                sock.send_multipart([record.topic.encode(), record.payload], zmq.NOBLOCK)
                sent += 1
        print(f"robotd: replayed {sent} messages on {bound}", file=sys.stderr)
    finally:
        if ipc_file is not None:
            ipc_file.remove()
        sock.close()
        context.term()


def _wait_for_subscriber(sock: zmq.Socket[bytes], endpoint: str) -> None:
    noted = False
    waited_s = 0.0
    while True:
        if sock.poll(int(POLL_SLICE_S * 1000), zmq.POLLIN):
            frame = sock.recv()
            if frame[:1] == b"\x01":
                return
        waited_s += POLL_SLICE_S
        if not noted and waited_s >= SUBSCRIBER_WAIT_NOTE_S:
            print(f"robotd: waiting for a subscriber on {endpoint}", file=sys.stderr)
            noted = True
