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


#: What the server binary is built from: a binary older than any of these is stale.
SOURCES = ("Cargo.toml", "Cargo.lock", "src", "env", "baselines", "protocol", "server")


def newest_source() -> tuple[float, pathlib.Path]:
    """The newest modification time among the server's sources, and its file."""
    newest = (0.0, ROOT)
    for name in SOURCES:
        p = ROOT / name
        files = [p] if p.is_file() else [f for f in p.rglob("*") if f.is_file() and (f.suffix == ".rs" or f.name == "Cargo.toml")]
        for f in files:
            newest = max(newest, (f.stat().st_mtime, f))
    return newest


@functools.lru_cache(maxsize=None)
def excavator_bin() -> pathlib.Path:
    """The server binary: $EXCAVATOR_BIN as given, else target/release/excavator if it is
    newer than every source it is built from (:data:`SOURCES`), else the one ``cargo build
    --release`` (the Makefile's ``build``) makes, once per test session. So the tests never
    run a binary older than the sources, and never rebuild one that `cargo test --release
    --workspace` has just built (its features are unified with the tests' dev-dependencies,
    so ``cargo build`` would compile the dependencies again with other features: minutes)."""
    env = os.environ.get("EXCAVATOR_BIN")
    if env:
        return pathlib.Path(env)
    binary = ROOT / "target" / "release" / "excavator"
    if binary.is_file() and binary.stat().st_mtime > newest_source()[0]:
        return binary
    cmd = [os.environ.get("CARGO", "cargo"), "build", "--release"]
    try:
        done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    except FileNotFoundError:
        pytest.exit(f"cargo is not on PATH: build the server with `{' '.join(cmd)}` elsewhere and set EXCAVATOR_BIN to it", returncode=4)
    if done.returncode != 0:
        pytest.exit(f"`{' '.join(cmd)}` failed (rc {done.returncode}), so there is no up-to-date server to test:\n{done.stderr[-4000:]}", returncode=4)
    # cargo leaves the binary's time alone when it had nothing to do: then it is up to
    # date although a source is newer (a touched, unchanged file).
    return binary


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
