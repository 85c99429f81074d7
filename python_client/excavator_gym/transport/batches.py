"""The ``Batch`` requests of a vector env's sub-environments, any number of them in flight.

One :class:`Batches` serves one :class:`~excavator_gym.vector.ExcavatorVectorEnv`: the
synchronous ``step`` and ``reset`` and the asynchronous ``send``/``recv`` all go through it.
:meth:`Batches.launch` sends the ops of a set of sub-environments (one ``Batch`` request
per server) without waiting; :meth:`Batches.wait` reads replies as they come, whichever
query ends first (:meth:`~excavator_gym.transport.client.Connection.wait_reply`), until a
condition holds. Each sub-environment's latest result is decoded into one preallocated
:class:`~excavator_gym.transport.fast.BatchReply` of ``num_envs`` rows (``rows``, row ``i``
is sub-environment ``i``; a sub-environment is in at most one request at a time, so rows
never collide), from which :meth:`Batches.take` copies the rows a caller returns.

Exactly once: every op carries its session's sequence number (``Server.seq``). A request
that times out is sent again with the same numbers (``Connection.retries`` times, each try
given ``timeout / (retries + 1)``), and the server applies it once; if every try times out,
its sessions are left uncertain (``Server.uncertain``) and their next request is sent as if
the lost one had been applied: a ``SequenceMismatch`` row says it was not, and that row is
sent again with the old number (``Server.sequenced`` does the same for one session).
"""

from __future__ import annotations

import collections
import itertools
import time

import numpy as np

from ..errors import ExcavatorError, RequestTimeout, SequenceMismatch
from .client import Connection, Server
from .fast import FAILED, WAS_RESET, BatchReply, decode_batch, encode_batch

#: :attr:`Batches.state` values: not in a request, in one, answered and waiting to be taken.
IDLE, IN_FLIGHT, READY = 0, 1, 2

#: Seconds past a try's own timeout after which the client stops waiting for zenoh to end
#: the query (it always has so far) and counts the try as timed out.
END_GRACE_S = 2.0

_ROW_FIELDS = ("kind",) + BatchReply.ROW_FIELDS
_DICT_FIELDS = ("termination", "errors", "resets", "surface_ahead")


class _Flight:
    """What one :meth:`Batches.launch` sends: ``actions`` ``(num_envs, 3)`` (``None``: only
    the resets), ``resets`` ``{env: (seed, scenario_json)}``; ``public``: its rows go to the
    ready queue that :meth:`Batches.take_ready` reads (else they are read by id)."""

    __slots__ = ("actions", "resets", "public")

    def __init__(self, actions, resets, public):
        self.actions, self.resets, self.public = actions, resets, public


class _Job:
    """One ``Batch`` request to one server: sub-environments ``group``, sequence numbers
    ``seqs``, the try ``attempt`` (0 first)."""

    __slots__ = ("flight", "server", "group", "seqs", "attempt", "rid", "deadline")

    def __init__(self, flight: _Flight, server: Server, group: list[int], seqs: list[int], attempt: int):
        self.flight, self.server, self.group, self.seqs, self.attempt = flight, server, group, seqs, attempt
        self.rid, self.deadline = 0, 0.0


class Batches:
    """The requests of ``len(sessions)`` sub-environments; sub-environment ``i`` lives on
    ``servers[server_of[i]]`` as session ``sessions[i]`` (the caller's list, read at each
    send).

    Attributes:
        rows: each sub-environment's latest result (a ``BatchReply`` of ``num_envs`` rows).
        state: :data:`IDLE`, :data:`IN_FLIGHT` or :data:`READY` per sub-environment.
        skipped: the sub-environments of the last launch that were not sent (their server
            was down).
        failed: ``{env: (server, group, RequestTimeout)}``: the sub-environments whose
            request timed out on every try, with their server and its group.
        whole: the sub-environments whose error in ``rows.errors`` refused their whole
            request (an error reply to the ``Batch``, or a reply that cannot be one).
        n_in_flight, n_ready: how many sub-environments are in flight, and ready in the
            queue of public launches.
    """

    def __init__(self, conn: Connection, servers: list[Server], server_of: list[int], sessions: list[bytes | None], obs_dim: int):
        n = len(sessions)
        self.conn, self.servers, self.sessions = conn, servers, sessions
        self._server_of = np.asarray(server_of, dtype=np.intp)
        self.obs_dim = obs_dim
        self.rows = BatchReply.empty(n, obs_dim)
        self.rows.kind[:] = FAILED
        self.state = np.zeros(n, dtype=np.int8)
        self.skipped = np.zeros(n, dtype=bool)
        self.failed: dict[int, tuple[Server, list[int], RequestTimeout]] = {}
        self.whole: set[int] = set()
        self.n_in_flight = 0
        self.n_ready = 0
        self._ready: collections.deque[np.ndarray] = collections.deque()
        self._jobs: dict[int, _Job] = {}
        self._tokens = itertools.count(1)

    @property
    def per_try(self) -> float:
        return self.conn.timeout / (self.conn.retries + 1)

    # -- sending -----------------------------------------------------------------------------

    def launch(self, ids, resets: dict[int, tuple[int | None, str | None]], actions: np.ndarray | None, down: set[str] | frozenset = frozenset(), public: bool = True) -> None:
        """Sends the ops of sub-environments ``ids`` (all :data:`IDLE`), one ``Batch`` per
        server, without waiting: with ``actions`` (``(num_envs, 3)``) each steps, or resets
        if it is in ``resets``; without, each resets (``ids`` are the keys of ``resets``).
        The sub-environments of a server in ``down`` are not sent (``skipped``) and are
        answered at once as failed."""
        idx = np.asarray(ids, dtype=np.intp)
        self._begin(idx)
        flight = _Flight(actions, resets, public)
        if len(self.servers) == 1:
            groups = [(0, idx.tolist())]
        else:
            where = self._server_of[idx]
            groups = [(s, idx[where == s].tolist()) for s in range(len(self.servers))]
        for s, group in groups:
            if not group:
                continue
            server = self.servers[s]
            if actions is not None and server.server_id in down:
                self.skipped[group] = True
                self._clear(group)
                self._done(flight, group)
                continue
            self._send(_Job(flight, server, group, self._seqs(server, group, True), 0))

    def _begin(self, idx: np.ndarray) -> None:
        """Rows ``idx`` go in flight: cleared of the last result's errors and extras."""
        r = self.rows
        r.kind[idx] = FAILED
        if self.failed or self.whole or any(getattr(r, name) for name in _DICT_FIELDS):
            ids = idx.tolist()
            for name in _DICT_FIELDS:
                d = getattr(r, name)
                if d:
                    for i in ids:
                        d.pop(i, None)
            for i in ids:
                self.failed.pop(i, None)
            self.whole.difference_update(ids)
        self.skipped[idx] = False
        self.state[idx] = IN_FLIGHT
        self.n_in_flight += len(idx)

    def _seqs(self, server: Server, group: list[int], ahead: bool) -> list[int]:
        """The sequence numbers of ``group``'s sessions; ``ahead``: a session left uncertain
        by an earlier timeout is sent as if the lost op had been applied."""
        sess = self.sessions
        return [server.seq[sess[i]] + (1 if ahead and sess[i] in server.uncertain else 0) for i in group]

    def _send(self, job: _Job) -> None:
        f, group = job.flight, job.group
        sess = [self.sessions[i] for i in group]
        acts = np.zeros((len(group), 3)) if f.actions is None else f.actions[group]
        local = {k: f.resets[i] for k, i in enumerate(group) if i in f.resets} if f.resets else None
        job.rid = self.conn.next_id()
        token = next(self._tokens)
        self._jobs[token] = job
        job.deadline = time.monotonic() + self.per_try
        try:
            job.server.send(encode_batch(job.rid, sess, job.seqs, acts, local), self.per_try, handler=self.conn.tracked(token))
        except Exception as e:  # nothing was sent: the rows are refused with the error
            del self._jobs[token]
            self._refuse(job, e)

    # -- receiving ---------------------------------------------------------------------------

    def wait(self, more) -> None:
        """Reads replies (retrying the tries that time out) while ``more()`` is true."""
        while more():
            if not self._jobs:
                raise RuntimeError("waiting for replies with no request in flight")
            left = min(j.deadline for j in self._jobs.values()) + END_GRACE_S - time.monotonic()
            got = self.conn.wait_reply(max(0.0, left))
            if got is not None:
                self._complete(*got)
                continue
            # zenoh did not end a query long after its timeout: count its try as timed out
            # (a late reply to it is ignored: its token is gone).
            now = time.monotonic()
            for token, job in list(self._jobs.items()):
                if job.deadline + END_GRACE_S <= now:
                    self._complete(token, None, None)

    def wait_for(self, ids) -> None:
        """Waits until none of ``ids`` is in flight."""
        ids = np.asarray(ids, dtype=np.intp)
        self.wait(lambda: bool((self.state[ids] == IN_FLIGHT).any()))

    def drain(self) -> None:
        """Waits for every request in flight and drops the ready queue."""
        self.wait(lambda: self.n_in_flight > 0)
        for ids in self._ready:
            self.state[ids] = IDLE
        self._ready.clear()
        self.n_ready = 0

    def take_ready(self, n: int) -> np.ndarray:
        """The first ``n`` ready sub-environments of public launches, in the order they were
        answered, then sorted; they are :data:`IDLE` again."""
        parts, got = [], 0
        while got < n:
            ids = self._ready.popleft()
            if got + len(ids) > n:
                self._ready.appendleft(ids[n - got:])
                ids = ids[:n - got]
            parts.append(ids)
            got += len(ids)
        idx = np.sort(np.concatenate(parts)) if len(parts) > 1 else np.sort(parts[0])
        self.state[idx] = IDLE
        self.n_ready -= n
        return idx

    def take(self, idx: np.ndarray) -> BatchReply:
        """Copies of rows ``idx`` (sorted, without repeats) of :attr:`rows`: row ``k`` is
        sub-environment ``idx[k]`` (the dict fields keyed by ``k`` too)."""
        r = self.rows
        if len(idx) == len(self.state):  # every row (idx is sorted, without repeats)
            out = BatchReply(**{name: getattr(r, name).copy() for name in _ROW_FIELDS}, **{name: dict(getattr(r, name)) for name in _DICT_FIELDS})
            return out
        out = BatchReply(**{name: getattr(r, name)[idx] for name in _ROW_FIELDS}, **{name: {} for name in _DICT_FIELDS})
        if any(getattr(r, name) for name in _DICT_FIELDS):
            pos = {int(i): k for k, i in enumerate(idx)}
            for name in _DICT_FIELDS:
                src, dst = getattr(r, name), getattr(out, name)
                for i, v in src.items():
                    if i in pos:
                        dst[pos[i]] = v
        return out

    def failures(self, idx) -> list[tuple[Server, list[int], RequestTimeout]]:
        """The timed-out requests of sub-environments ``idx``, each once, in the order of
        their first sub-environment."""
        if not self.failed:
            return []
        out, seen = [], set()
        for i in idx:
            f = self.failed.get(int(i))
            if f is not None and id(f) not in seen:
                seen.add(id(f))
                out.append(f)
        return out

    def mark_reset(self, done: dict[int, tuple[np.ndarray, dict]]) -> None:
        """Sub-environments that began an episode outside a ``Batch`` (a create): ready at
        once, as resets with ``(obs, task)``."""
        if not done:
            return
        ids = sorted(done)
        self._begin(np.asarray(ids, dtype=np.intp))
        self._clear(ids)
        for i in ids:
            self.rows.kind[i] = WAS_RESET
            self.rows.resets[i] = done[i]
        self._done(_Flight(None, {}, True), ids)

    def _complete(self, token: int, ok: bytes | None, err: bytes | None) -> None:
        """The end of a try: its rows decoded into :attr:`rows` and done, or tried again."""
        job = self._jobs.pop(token, None)
        if job is None:
            return  # a try already counted as timed out
        server, group, seqs = job.server, job.group, job.seqs
        try:
            r = decode_batch(server.outcome(ok, err, self.per_try), job.rid, len(group), self.obs_dim)
        except RequestTimeout as e:
            if job.attempt < self.conn.retries:
                # The same ops with the same numbers: the server applies them once.
                job.attempt += 1
                self._send(job)
                return
            for i in group:
                server.uncertain.add(self.sessions[i])
            failure = (server, group, e)
            for i in group:
                self.failed[i] = failure
            self._clear(group)
            self._done(job.flight, group)
            return
        except ExcavatorError as e:  # an error reply to the whole batch: nothing applied
            self._refuse(job, e)
            return
        if not r.errors and not server.uncertain:
            # The common case, every row applied: the rows are copied as arrays (a Python
            # loop over the rows was a third of a large batch's time).
            for k, i in enumerate(group):
                server.seq[self.sessions[i]] = seqs[k] + 1
            self._take_rows(r, group)
            self._done(job.flight, group)
            return
        retry_rows, done = [], []
        for k, i in enumerate(group):
            sid = self.sessions[i]
            err_k = r.errors.get(k)
            if isinstance(err_k, SequenceMismatch) and sid in server.uncertain and seqs[k] == server.seq[sid] + 1:
                # The lost op was not applied: this one goes again with the old number.
                server.uncertain.discard(sid)
                retry_rows.append(i)
                continue
            if err_k is None or (sid in server.uncertain and not isinstance(err_k, SequenceMismatch)):
                # Applied (or refused after passing the sequence check).
                server.seq[sid] = seqs[k] + (1 if err_k is None else 0)
                server.uncertain.discard(sid)
            self._take_row(r, k, i)
            done.append(i)
        if done:
            self._done(job.flight, done)
        if retry_rows:
            if job.attempt < self.conn.retries:
                self._send(_Job(job.flight, server, retry_rows, self._seqs(server, retry_rows, False), job.attempt + 1))
            else:
                # Out of tries: the rows are left failed without an error (they did not
                # step), as the synchronous path has always done.
                self._clear(retry_rows)
                self._done(job.flight, retry_rows)

    def _refuse(self, job: _Job, e: Exception) -> None:
        self._clear(job.group)
        for i in job.group:
            self.rows.errors[i] = e
            self.whole.add(i)
        self._done(job.flight, job.group)

    def _done(self, flight: _Flight, ids: list[int]) -> None:
        idx = np.asarray(ids, dtype=np.intp)
        self.n_in_flight -= len(ids)
        if flight.public:
            self.state[idx] = READY
            self._ready.append(idx)
            self.n_ready += len(ids)
        else:
            self.state[idx] = IDLE

    def _clear(self, ids) -> None:
        """Rows ``ids`` as a reply that never came: failed, zeros."""
        idx = np.asarray(ids, dtype=np.intp)
        r = self.rows
        r.kind[idx] = FAILED
        for name in BatchReply.ROW_FIELDS:
            getattr(r, name)[idx] = 0

    def _take_rows(self, r: BatchReply, group: list[int]) -> None:
        """Every row of ``r`` into rows ``group`` of :attr:`rows` (``r`` has no errors)."""
        out, idx = self.rows, np.asarray(group, dtype=np.intp)
        for name in _ROW_FIELDS:
            getattr(out, name)[idx] = getattr(r, name)
        for name in ("termination", "resets", "surface_ahead"):
            src = getattr(r, name)
            if src:
                dst = getattr(out, name)
                for k, v in src.items():
                    dst[group[k]] = v

    def _take_row(self, r: BatchReply, k: int, i: int) -> None:
        """Row ``k`` of ``r`` into row ``i`` of :attr:`rows`."""
        out = self.rows
        for name in _ROW_FIELDS:
            getattr(out, name)[i] = getattr(r, name)[k]
        for name in _DICT_FIELDS:
            src = getattr(r, name)
            if k in src:
                getattr(out, name)[i] = src[k]


__all__ = ["Batches", "IDLE", "IN_FLIGHT", "READY"]
