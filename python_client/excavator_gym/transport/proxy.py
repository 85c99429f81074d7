"""Zenoh from a forked process.

zenoh's runtime threads do not survive ``fork``: a process forked from one that had
started zenoh (an ``AsyncVectorEnv`` or ``SubprocVecEnv`` worker under the default start
method) inherits the runtime without its threads, and zenoh calls there hang. Such a
process talks to zenoh through a helper, a fresh interpreter started with ``subprocess``
(``python -m excavator_gym.transport.proxy``, so also from daemonic workers), that holds the
zenoh session and answers the few calls the client makes (``get``, liveliness ``get``)
over its stdin and stdout, in order. :class:`ProxySession` offers those calls with the
shapes of zenoh's own objects, so the client's code is the same either way. A query with a
callback handler (``Connection.tracked``) runs its callbacks when its answer is read: by
:meth:`ProxySession.pump`, or by reading a later query, since the answers come in order.
"""

from __future__ import annotations

import collections
import json
import pickle
import struct
import subprocess
import sys

import zenoh

from .config import zenoh_config

_LEN = struct.Struct("<I")


def _write(f, obj) -> None:
    b = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    f.write(_LEN.pack(len(b)) + b)
    f.flush()


def _read(f):
    h = f.read(_LEN.size)
    if len(h) < _LEN.size:
        raise EOFError("zenoh proxy closed")
    (n,) = _LEN.unpack(h)
    return pickle.loads(f.read(n))


class _Bytes:
    def __init__(self, b: bytes):
        self._b = b

    def to_bytes(self) -> bytes:
        return self._b


class _Sample:
    def __init__(self, key: str, payload: bytes):
        self.key_expr = key
        self.payload = _Bytes(payload)


class _Reply:
    def __init__(self, kind: str, key: str, payload: bytes):
        self.ok = _Sample(key, payload) if kind == "ok" else None
        self.err = _Sample(key, payload) if kind != "ok" else None


class _Pending:
    """The replies of one query, read from the helper when iterated (after those of the
    queries sent before it)."""

    def __init__(self, proxy: "ProxySession"):
        self._proxy = proxy
        self.replies: list | None = None
        proxy._order.append(self)

    def __iter__(self):
        while self.replies is None:
            self._proxy.pump()
        return iter(self.replies)


class _Liveliness:
    def __init__(self, proxy: "ProxySession"):
        self._proxy = proxy

    def get(self, key: str, timeout: float | None = None):
        _write(self._proxy._proc.stdin, ("alive", key, None, timeout, None))
        return _Pending(self._proxy)


class ProxySession:
    """The subset of ``zenoh.Session`` the client uses, served by a helper process."""

    def __init__(self, endpoint, config):
        self._proc = subprocess.Popen([sys.executable, "-m", "excavator_gym.transport.proxy", json.dumps([endpoint, config])], stdin=subprocess.PIPE, stdout=subprocess.PIPE)
        # The queries sent and not yet read, in order: a _Pending or a callback handler.
        self._order: collections.deque = collections.deque()

    def get(self, key: str, handler=None, *, payload: bytes | None = None, timeout: float | None = None, attachment=None):
        # ``attachment`` (the client's secret, WIRE.md "Clients") goes with the query, so a
        # forked child is the same client as its parent.
        _write(self._proc.stdin, ("get", key, payload, timeout, attachment))
        if handler is None:
            return _Pending(self)
        self._order.append(handler)
        return None

    def waiting(self) -> bool:
        """Whether a query's answer is still to be read."""
        return bool(self._order)

    def pump(self) -> None:
        """Reads the oldest query's answer: stores it in its ``_Pending``, or runs its
        callback handler (each reply, then the end)."""
        entry = self._order.popleft()
        replies = [_Reply(*r) for r in _read(self._proc.stdout)]
        if isinstance(entry, _Pending):
            entry.replies = replies
            return
        for r in replies:
            entry.callback(r)
        if entry.drop is not None:
            entry.drop()

    def liveliness(self) -> _Liveliness:
        return _Liveliness(self)

    def close(self) -> None:
        try:
            self._proc.stdin.close()
            self._proc.wait(5)
        except Exception:
            self._proc.kill()


def _serve(endpoint, config) -> None:
    session = zenoh.open(zenoh_config(endpoint, config))
    inp, out = sys.stdin.buffer, sys.stdout.buffer
    try:
        while True:
            try:
                op, key, payload, timeout, attachment = _read(inp)
            except EOFError:
                return
            src = session.get(key, payload=payload, timeout=timeout, attachment=attachment) if op == "get" else session.liveliness().get(key, timeout=timeout)
            replies = []
            for r in src:
                if r.ok is not None:
                    replies.append(("ok", str(r.ok.key_expr), r.ok.payload.to_bytes()))
                else:
                    replies.append(("err", "", r.err.payload.to_bytes()))
            _write(out, replies)
    finally:
        session.close()


if __name__ == "__main__":
    _endpoint, _config = json.loads(sys.argv[1])
    _serve(_endpoint, _config)
