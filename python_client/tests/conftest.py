"""A real ``excavator serve`` process on a free loopback port per test module (or per
test, where a test kills it)."""

from __future__ import annotations

import os
import pathlib
import signal
import socket
import subprocess
import time
import uuid

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


def excavator_bin() -> pathlib.Path:
    """The server binary: $EXCAVATOR_BIN, else target/release/excavator (built by `make
    test`'s cargo step; built here if missing)."""
    env = os.environ.get("EXCAVATOR_BIN")
    if env:
        return pathlib.Path(env)
    path = ROOT / "target" / "release" / "excavator"
    if not path.exists():
        subprocess.run(["cargo", "build", "--release", "--bin", "excavator"], cwd=ROOT, check=True)
    return path


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class ServerProcess:
    """``excavator serve`` on ``tcp/127.0.0.1:<port>`` with a unique server id."""

    def __init__(self, port: int | None = None, server_id: str | None = None, extra: list[str] | None = None):
        self.port = port or free_port()
        self.server_id = server_id or f"pytest-{uuid.uuid4().hex[:8]}"
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.extra = extra or []
        self.proc: subprocess.Popen | None = None

    def start(self) -> "ServerProcess":
        self.proc = subprocess.Popen(
            [str(excavator_bin()), "serve", "--listen", self.endpoint, "--server-id", self.server_id, *self.extra],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
        )
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited: {self.proc.stderr.read().decode(errors='replace')}")
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", self.port)) == 0:
                    return self
            time.sleep(0.05)
        raise RuntimeError(f"server did not listen on {self.endpoint}")

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.proc = None

    def kill(self) -> None:
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait()
            self.proc = None


def reset_until_reconnected(env, seconds: float = 15.0, **kw):
    """``env.reset(**kw)``, retried while the client has not yet reconnected to a restarted
    server (``ServerUnavailable``); other errors propagate."""
    from excavator_gym import ServerUnavailable

    deadline = time.monotonic() + seconds
    while True:
        try:
            return env.reset(**kw)
        except ServerUnavailable:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)


@pytest.fixture(scope="module")
def server():
    s = ServerProcess().start()
    yield s
    s.stop()


@pytest.fixture
def fresh_server():
    s = ServerProcess().start()
    yield s
    s.stop()
