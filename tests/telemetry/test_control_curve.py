"""CURVE on the control socket: refused without keys, authorised keys in, unknown keys out."""

from __future__ import annotations

import logging
import os
import stat
import threading
import time

import pytest
import zmq
import zmq.auth

from robotd.config import ControlConfig
from robotd.control import ControlClient, ControlError, ControlServer
from robotd.curve import (
    SERVER_KEY_NAME,
    ZAP_ENDPOINT,
    CurveError,
    ZapHandler,
    load_authorized_keys,
    load_key_pair,
    read_key_file,
    server_key_pair,
    write_key_pair,
)
from robotd.zmq_util import is_loopback


class Serving:
    def __init__(self, server: ControlServer) -> None:
        self.server = server
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            self.server.poll()
            time.sleep(0.002)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)


@pytest.fixture
def keys_dir(tmp_path):
    directory = tmp_path / "clients.d"
    directory.mkdir()
    write_key_pair(directory, "laptop")
    # the client keeps its secret elsewhere; the server's folder only needs the public half
    (tmp_path / "laptop.key_secret").write_bytes((directory / "laptop.key_secret").read_bytes())
    (tmp_path / "laptop.key_secret").chmod(0o600)
    (directory / "laptop.key_secret").unlink()
    return directory


def _curve_server(tmp_path, keys_dir, **kwargs) -> ControlServer:
    config = ControlConfig(endpoint="tcp://127.0.0.1:*", authorized_keys_dir=str(keys_dir))
    # CURVE forced on loopback: the tests may only use 127.0.0.1, the code path is the same
    server = ControlServer(config, state_dir=tmp_path / "state", curve=True, **kwargs)
    server.register("status", lambda f: {"secret": "robot data"})
    return server


@pytest.mark.parametrize("endpoint", ["tcp://0.0.0.0:*", "tcp://*:*", "tcp://eth0:5556",
                                      "tcp://192.168.1.20:5556", "tcp://[::]:5556"])
def test_a_non_loopback_bind_without_client_keys_is_refused_before_binding(tmp_path, endpoint):
    config = ControlConfig(endpoint=endpoint, authorized_keys_dir=str(tmp_path / "none"))
    server = ControlServer(config, state_dir=tmp_path / "state")
    with pytest.raises(ControlError, match=r"needs CURVE .* holds no client keys") as info:
        server.open()
    assert "\n" not in str(info.value)
    assert server.endpoint == ""
    assert not (tmp_path / "state").exists()  # nothing was made either


def test_loopback_detection():
    for endpoint in ("tcp://127.0.0.1:5556", "tcp://127.3.2.1:1", "tcp://localhost:1",
                     "tcp://[::1]:5556", "ipc:///run/robotd/control", "inproc://x"):
        assert is_loopback(endpoint), endpoint
    for endpoint in ("tcp://0.0.0.0:1", "tcp://*:1", "tcp://lo:1", "tcp://10.0.0.1:1",
                     "tcp://robot.local:1", "tcp://[::]:1"):
        assert not is_loopback(endpoint), endpoint


def test_an_authorised_client_gets_answers_and_others_do_not(tmp_path, keys_dir, caplog):
    caplog.set_level(logging.DEBUG, logger="robotd")
    server = _curve_server(tmp_path, keys_dir)
    server.open()
    assert server.curve and server.server_public_key is not None
    serving = Serving(server)
    try:
        laptop = load_key_pair(tmp_path / "laptop.key_secret")
        with ControlClient(server.endpoint, timeout_s=5,
                           server_public_key=server.server_public_key,
                           client_keys=laptop) as client:
            assert client.call("status")["secret"] == "robot data"
        # a key the server does not know: the handshake is refused, no reply ever comes
        with ControlClient(server.endpoint, timeout_s=0.5,
                           server_public_key=server.server_public_key) as stranger, \
                pytest.raises(ControlError, match="no reply"):
            stranger.call("status")
        # no CURVE at all: refused too
        with ControlClient(server.endpoint, timeout_s=0.5) as plain, \
                pytest.raises(ControlError, match="no reply"):
            plain.call("status")
        # the right client key, but a forged server key: the client refuses the server
        with ControlClient(server.endpoint, timeout_s=0.5,
                           server_public_key=zmq.curve_keypair()[0],
                           client_keys=laptop) as fooled, \
                pytest.raises(ControlError, match="no reply"):
            fooled.call("status")
        assert server.stats["clients_refused"] >= 1
    finally:
        serving.stop()
        server.close()
    messages = [r.getMessage() for r in caplog.records]
    assert any("client 'laptop' connected" in m for m in messages)
    assert "control: status (from laptop)" in messages  # the ZAP user id names the client
    assert any("not authorised" in m for m in messages)


def test_the_server_key_pair_is_made_once_with_a_private_secret(tmp_path, keys_dir):
    state = tmp_path / "state"
    first = server_key_pair(state)
    secret_file = state / f"{SERVER_KEY_NAME}.key_secret"
    assert stat.S_IMODE(secret_file.stat().st_mode) == 0o600
    assert read_key_file(state / f"{SERVER_KEY_NAME}.key") == (first.public, None)
    assert server_key_pair(state) == first  # reused, never replaced
    assert zmq.curve_public(first.secret) == first.public
    server = _curve_server(tmp_path, keys_dir)
    server.open()
    assert server.server_public_key == first.public
    server.close()


def test_a_secret_key_readable_by_others_is_refused(tmp_path, keys_dir):
    server_key_pair(tmp_path / "state")
    (tmp_path / "state" / f"{SERVER_KEY_NAME}.key_secret").chmod(0o644)
    with pytest.raises(CurveError, match=r"readable by others \(mode 0644\); chmod 600"):
        _curve_server(tmp_path, keys_dir).open()


def test_key_files_from_pyzmq_and_malformed_ones(tmp_path):
    _public_file, secret_file = zmq.auth.create_certificates(str(tmp_path), "pyzmq")
    public, secret = zmq.auth.load_certificate(secret_file)
    assert read_key_file(secret_file) == (public, secret)
    assert load_authorized_keys(tmp_path) == {public: "pyzmq"}
    bad = tmp_path / "bad.key"
    bad.write_text('public-key = "tooshort"\n')
    with pytest.raises(CurveError, match=r"bad\.key: the public key is not a 40-character"):
        load_authorized_keys(tmp_path)
    bad.write_text("just some text\n")
    with pytest.raises(CurveError, match="no public-key line"):
        read_key_file(bad)
    with pytest.raises(CurveError, match="cannot read the key file"):
        read_key_file(tmp_path / "missing.key")
    assert load_authorized_keys(tmp_path / "nowhere") == {}
    with pytest.raises(CurveError, match="cannot create the key file"):
        write_key_pair(tmp_path, "pyzmq")  # never overwrites an existing key


def test_reloading_the_key_folder_lets_a_new_client_in(tmp_path, keys_dir):
    server = _curve_server(tmp_path, keys_dir)
    server.open()
    serving = Serving(server)
    try:
        write_key_pair(tmp_path, "tablet")
        tablet = load_key_pair(tmp_path / "tablet.key_secret")
        (keys_dir / "tablet.key").write_bytes((tmp_path / "tablet.key").read_bytes())
        with ControlClient(server.endpoint, timeout_s=0.5,
                           server_public_key=server.server_public_key,
                           client_keys=tablet) as client, \
                pytest.raises(ControlError, match="no reply"):
            client.call("status")  # not yet: keys are read at start and on reload
        assert server.reload_authorized_keys() == 2
        with ControlClient(server.endpoint, timeout_s=5,
                           server_public_key=server.server_public_key,
                           client_keys=tablet) as client:
            assert client.call("status")["ok"]
    finally:
        serving.stop()
        server.close()


def test_the_zap_handler_answers_malformed_requests(zctx):
    zap = ZapHandler(zctx, {})
    req = zctx.socket(zmq.REQ)
    req.setsockopt(zmq.LINGER, 0)
    req.connect(ZAP_ENDPOINT)
    req.send_multipart([b"2.0", b"id-1"])
    deadline = time.monotonic() + 5
    while not req.poll(10) and time.monotonic() < deadline:
        zap.poll()
    assert req.recv_multipart()[:3] == [b"1.0", b"id-1", b"500"]
    with pytest.raises(CurveError, match="another authenticator"):
        ZapHandler(zctx, {})
    req.close()
    zap.close()
    zap.close()


def test_key_files_are_created_with_their_modes_whatever_the_umask(tmp_path):
    old = os.umask(0)
    try:
        public_path, secret_path = write_key_pair(tmp_path, "x")
    finally:
        os.umask(old)
    assert stat.S_IMODE(secret_path.stat().st_mode) == 0o600
    assert stat.S_IMODE(public_path.stat().st_mode) == 0o644
