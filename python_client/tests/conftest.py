"""A real ``excavator serve`` process on a free loopback port per test module (or per
test, where a test kills it)."""

from __future__ import annotations

import os
import pathlib
import subprocess
import time
import uuid

import pytest

from excavator_gym.local_server import LocalServer, free_port  # noqa: F401 (free_port: used by the tests)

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
