"""A real ``excavator serve`` process on a free loopback port per test module (or per
test, where a test kills it)."""

from __future__ import annotations

import functools
import os
import pathlib
import subprocess
import time
import uuid

import pytest

from excavator_gym.tools.local_server import LocalServer, free_port  # noqa: F401 (free_port: used by the tests)

ROOT = pathlib.Path(__file__).resolve().parents[2]


@functools.lru_cache(maxsize=None)
def excavator_bin() -> pathlib.Path:
    """The server binary: $EXCAVATOR_BIN as given, else target/release/excavator brought up
    to date by ``cargo build --release`` (the Makefile's ``build``) once per test session:
    a no-op when it is (cargo, which knows what the binary depends on, decides), so the
    tests never run a binary older than the sources."""
    env = os.environ.get("EXCAVATOR_BIN")
    if env:
        return pathlib.Path(env)
    cmd = [os.environ.get("CARGO", "cargo"), "build", "--release"]
    try:
        done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    except FileNotFoundError:
        pytest.exit(f"cargo is not on PATH: build the server with `{' '.join(cmd)}` elsewhere and set EXCAVATOR_BIN to it", returncode=4)
    if done.returncode != 0:
        pytest.exit(f"`{' '.join(cmd)}` failed (rc {done.returncode}), so there is no up-to-date server to test:\n{done.stderr[-4000:]}", returncode=4)
    return ROOT / "target" / "release" / "excavator"


class ServerProcess(LocalServer):
    """The project's ``excavator serve`` (see :func:`excavator_bin`) with a ``pytest-`` id."""

    def __init__(self, port: int | None = None, server_id: str | None = None, extra: list[str] | None = None):
        super().__init__(excavator_bin(), port, server_id or f"pytest-{uuid.uuid4().hex[:8]}", extra)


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
