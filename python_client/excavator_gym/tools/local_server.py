"""An ``excavator serve`` process on a free loopback port, for the demo and the tests."""

from __future__ import annotations

import signal
import socket
import subprocess
import tempfile
import time
import uuid


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class LocalServer:
    """``excavator serve`` on ``tcp/127.0.0.1:<port>`` with a unique server id.

    Arguments:
        binary: path of the ``excavator`` binary.
        port: the port (default: a free one).
        server_id: the server id (default: ``local-<random>``).
        extra: more ``excavator serve`` arguments.
    """

    def __init__(self, binary: str, port: int | None = None, server_id: str | None = None, extra: list[str] | None = None):
        self.binary = str(binary)
        self.port = port or free_port()
        self.server_id = server_id or f"local-{uuid.uuid4().hex[:8]}"
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.extra = extra or []
        self.proc: subprocess.Popen | None = None
        self.log = None

    def start(self, timeout: float = 20.0):
        """Starts the process and waits until it listens. Its log goes to a temporary file
        (a pipe nobody reads could fill up and stall the server), shown if it exits early."""
        self.log = tempfile.TemporaryFile()
        # A session of its own: the server's heavy workers run SCHED_IDLE (docs/serve.md,
        # fair shares), which shares CPU within the server's autogroup only; in the caller's
        # session a CPU-bound trainer would starve its batches.
        self.proc = subprocess.Popen(
            [self.binary, "serve", "--listen", self.endpoint, "--server-id", self.server_id, *self.extra],
            stdout=subprocess.DEVNULL, stderr=self.log, start_new_session=True,
        )
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                self.log.seek(0)
                raise RuntimeError(f"server exited: {self.log.read().decode(errors='replace')}")
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", self.port)) == 0:
                    return self
            time.sleep(0.05)
        self.kill()
        raise RuntimeError(f"server did not listen on {self.endpoint}")

    def stop(self) -> None:
        """SIGTERM (a graceful shutdown), SIGKILL after 10 s."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.proc = None
        self._close_log()

    def kill(self) -> None:
        """SIGKILL: the server disappears without a goodbye."""
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait()
            self.proc = None
        self._close_log()

    def _close_log(self) -> None:
        if self.log is not None:
            self.log.close()
            self.log = None
