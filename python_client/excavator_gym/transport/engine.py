"""The client's one exactly-once path: the sessions of an environment, their sequence
numbers, the retries and the typed errors, for a single ``Step`` or ``Reset`` request and
for ``Batch`` requests in flight alike.

One :class:`Engine` serves one environment: the single env's ``step`` and ``reset`` (one
slot) and the vector env's ``step``, ``reset`` and ``send``/``recv`` (one slot per
sub-environment) all go through it, and nothing else writes a sequence number or decides
a retry. Slot ``i`` lives on ``servers[server_of[i]]`` as session ``sessions[i]``.

A ``Batch`` launch (:meth:`Engine.launch`) sends the ops of a set of slots, one request
per server, without waiting, with a
:meth:`~excavator_gym.transport.client.Connection.tracked` handler, so any number are in
flight; :meth:`Engine.wait` reads replies as they come, whichever query ends first, until
a condition holds. Each slot's latest result is decoded into one preallocated
:class:`~excavator_gym.transport.fast.BatchReply` of one row per slot (``rows``; a slot is
in at most one request at a time, so rows never collide), from which :meth:`Engine.take`
copies the rows a caller returns. :meth:`Engine.step` and :meth:`Engine.reset` send one
``Step`` or ``Reset`` request and wait for it. Both go through the same tries
(:meth:`Engine._answered`) and the same rule (:meth:`Engine._settle`).

Exactly once (``protocol/WIRE.md``, "Exactly-once steps"), one rule for every request:

- every op carries its session's sequence number (``seq``: the steps and resets applied
  since the create); an op applied moves it up by one;
- a try that times out is sent again with the same numbers (``Connection.retries``
  times, each try given ``timeout / (retries + 1)``), and the server applies it once;
- if every try times out, or the reply is no answer (``ProtocolError``), the session is
  left ``uncertain``: the lost op may or may not have been applied. Its next op is sent as
  if it had been (number + 1): applied, or refused by an error that comes after the
  sequence check, it was; refused as ``SequenceMismatch``, it was not, and the op is sent
  again at once with the old number (not counted as a try: the server answered). The
  lost op itself is never sent again;
- an error reply changes nothing (the error is raised, typed); a request that times out
  raises :class:`~excavator_gym.errors.RequestTimeout` naming the server.
"""

from __future__ import annotations

import collections
import itertools
import time

import numpy as np

from ..errors import (
    ActionOutOfRange, EpisodeOver, InvalidScenario, LimitExceeded, NonFiniteAction, ProtocolError, QuotaExceeded, RequestTimeout,
    SequenceMismatch, ServerError, Unavailable, WrongActionLength,
)
from . import wire
from .client import Connection, Server
from .fast import FAILED, WAS_RESET, BatchReply, decode_batch, decode_step, encode_batch, encode_step

#: :attr:`Engine.state` values: not in a request, in one, answered and waiting to be taken.
IDLE, IN_FLIGHT, READY = 0, 1, 2

#: Seconds past a try's own timeout after which the client stops waiting for zenoh to end
#: the query (it always has so far) and counts the try as timed out.
END_GRACE_S = 2.0

#: The errors a ``Step`` or ``Reset`` op gets only after its sequence number was accepted
#: (``protocol/WIRE.md``, "Which error wins"): such a refusal of an op sent as if the lost
#: one had been applied says that it was.
PASSED_SEQUENCE_CHECK = (WrongActionLength, NonFiniteAction, ActionOutOfRange, EpisodeOver, InvalidScenario, LimitExceeded)

#: Request kinds.
BATCH, STEP, RESET = 0, 1, 2

_ROW_FIELDS = ("kind",) + BatchReply.ROW_FIELDS
_DICT_FIELDS = BatchReply.DICT_FIELDS


class _Flight:
    """What one launch sends. ``kind`` :data:`BATCH`: ``actions`` ``(num_slots, 3)``
    (``None``: only the resets), ``resets`` ``{slot: (seed, scenario_json)}``; ``public``:
    its rows go to the ready queue that :meth:`Engine.take_ready` reads (else they are read
    by id). :data:`STEP` (``actions`` the action) or :data:`RESET` (``resets`` the one
    reset) of one slot: ``result`` or ``error`` once ``done``."""

    __slots__ = ("kind", "actions", "resets", "public", "done", "result", "error")

    def __init__(self, kind, actions, resets, public):
        self.kind, self.actions, self.resets, self.public = kind, actions, resets, public
        self.done, self.result, self.error = False, None, None


class _Job:
    """One request to one server: slots ``group``, sequence numbers ``seqs``, the try
    ``attempt`` (0 first; a try is counted when it times out)."""

    __slots__ = ("flight", "server", "group", "seqs", "attempt", "rid", "deadline")

    def __init__(self, flight: _Flight, server: Server, group: list[int], seqs: list[int], attempt: int):
        self.flight, self.server, self.group, self.seqs, self.attempt = flight, server, group, seqs, attempt
        self.rid, self.deadline = 0, 0.0


class Engine:
    """The sessions of ``num_slots`` slots, slot ``i`` on ``servers[server_of[i]]``.

    Attributes:
        sessions: each slot's session id (``None``: none yet, or lost). Written here only.
        seq: each slot's sequence number as the client counts it.
        uncertain: the slots whose last op was lost (see the module's docstring).
        rows: each slot's latest ``Batch`` result (a ``BatchReply`` of ``num_slots`` rows).
        state: :data:`IDLE`, :data:`IN_FLIGHT` or :data:`READY` per slot (``Batch`` ops).
        skipped: the slots of the last launch that were not sent (their server was down).
        failed: ``{slot: (server, group, RequestTimeout)}``: the slots whose request timed
            out on every try, with their server and its group.
        whole: the slots whose error in ``rows.errors`` refused their whole request (an
            error reply to the ``Batch``, or a reply that cannot be one).
        n_in_flight, n_ready: how many slots are in flight, and ready in the queue of
            public launches.
    """

    def __init__(self, conn: Connection, servers: list[Server], server_of: list[int], num_slots: int, obs_dim: int):
        n = int(num_slots)
        self.conn, self.servers = conn, servers
        self._server_of = np.asarray(server_of, dtype=np.intp)
        self.obs_dim = obs_dim
        self.sessions: list[bytes | None] = [None] * n
        self.seq = np.zeros(n, dtype=np.int64)
        self.uncertain: set[int] = set()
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

    def server_of(self, i: int) -> Server:
        return self.servers[self._server_of[i]]

    # -- sessions ----------------------------------------------------------------------------

    def create(self, ids, seeds, texts, mode: str, in_flight: int = 1) -> dict[int, tuple[np.ndarray, dict]]:
        """Creates the sessions of slots ``ids`` (each with ``seeds[i]``, ``texts[i]`` and
        the wire ``mode``), up to ``in_flight`` requests in flight together, and returns
        ``{i: (obs, task)}``, their first observations and tasks. A create refused as
        ``Unavailable`` (queue full, e.g. by another client) is sent again after a pause,
        until the connection's timeout; ``QuotaExceeded`` is never retried: it is raised
        with the server's limits (checked against the spec before anything is sent, where
        it can be). If any create fails, every session this call created is closed (also
        those whose reply came after the failure) and the first error is raised."""
        todo = [(i, self.server_of(i)) for i in ids]
        self._check_session_quota(todo)
        wave_size = max(1, int(in_flight))
        made, first_error = [], None
        deadline = time.monotonic() + self.conn.timeout
        while todo and first_error is None:
            wave, todo = todo[:wave_size], todo[wave_size:]
            pending = [(i, server, server.start_request(Server.create_body(texts[i], mode, seeds[i]))) for i, server in wave]
            busy = []
            for i, server, started in pending:
                try:
                    sid, obs, task = server.created(server.finish_request(started))
                except Unavailable as e:  # queue full: nothing was created; send it again
                    if time.monotonic() < deadline:
                        busy.append((i, server))
                    elif first_error is None:
                        first_error = e
                    continue
                except QuotaExceeded as e:  # a limit of this client's: not retried
                    if first_error is None:
                        sp = server.spec
                        first_error = QuotaExceeded(
                            f"{e.message} (server `{server.server_id}`: max_sessions_per_client {sp.max_sessions_per_client}, "
                            f"max_in_flight_per_client {sp.max_in_flight_per_client}; this client keeps {wave_size} creates in flight)"
                        )
                    continue
                except Exception as e:  # every in-flight create is read before raising
                    if first_error is None:
                        first_error = e
                    continue
                made.append((i, server, sid, obs, task))
            if busy:
                time.sleep(0.05)
                todo = busy + todo
        if first_error is not None:
            for _, server, sid, _, _ in made:
                try:
                    server.close_session(sid)
                except Exception:
                    pass
            raise first_error
        out = {}
        for i, _, sid, obs, task in made:
            self.sessions[i] = sid
            self.seq[i] = 0
            self.uncertain.discard(i)
            out[i] = (obs, task)
        return out

    def _check_session_quota(self, todo: list[tuple[int, Server]]) -> None:
        """Raises :class:`~excavator_gym.errors.QuotaExceeded` before anything is created
        when a server would hold more of these sessions than its spec's
        ``max_sessions_per_client``."""
        for server in {id(s): s for _, s in todo}.values():
            held = sum(1 for i, sid in enumerate(self.sessions) if sid is not None and self.server_of(i) is server)
            want = held + sum(1 for _, s in todo if s is server)
            cap = server.spec.max_sessions_per_client
            if want > cap:
                raise QuotaExceeded(
                    f"server `{server.server_id}` lets one client hold at most {cap} sessions (max_sessions_per_client); "
                    f"this client needs {want} there: use fewer sub-environments per server, or more servers"
                )

    def forget(self, i: int) -> None:
        """Slot ``i``'s session is gone (``UnknownSession``: reclaimed, or the server
        restarted): its next reset creates one."""
        self.sessions[i] = None
        self.seq[i] = 0
        self.uncertain.discard(i)

    def close(self, skip=frozenset()) -> None:
        """Closes every slot's session, quietly (not on the servers whose ids are in
        ``skip``: down), and forgets them."""
        for i, sid in enumerate(self.sessions):
            if sid is not None and self.server_of(i).server_id not in skip:
                try:
                    self.server_of(i).close_session(sid)
                except Exception:
                    pass
        for i in range(len(self.sessions)):
            self.forget(i)

    # -- one request, waited for --------------------------------------------------------------

    def step(self, i: int, action: np.ndarray) -> dict:
        """Steps slot ``i`` with one ``Step`` request: the ``StepReply`` as a dict (fast
        path, no generic decoding); errors raise."""
        return self._one(_Flight(STEP, action, None, False), i)

    def reset(self, i: int, seed: int | None, scenario: str | None) -> tuple[np.ndarray, dict]:
        """Resets slot ``i`` with one ``Reset`` request: the first observation and task."""
        return self._one(_Flight(RESET, None, {i: (seed, scenario)}, False), i)

    def _one(self, f: _Flight, i: int):
        self._send(_Job(f, self.server_of(i), [i], self._numbers([i]), 0))
        if not f.done:  # it is, unless its reply is still to come
            self.wait(lambda: not f.done)
        if f.error is not None:
            raise f.error
        return f.result

    # -- batches -----------------------------------------------------------------------------

    def launch(self, ids, resets: dict[int, tuple[int | None, str | None]], actions: np.ndarray | None, down: set[str] | frozenset = frozenset(), public: bool = True) -> None:
        """Sends the ops of slots ``ids`` (all :data:`IDLE`), one ``Batch`` per server,
        without waiting: with ``actions`` (``(num_slots, 3)``) each steps, or resets if it
        is in ``resets``; without, each resets (``ids`` are the keys of ``resets``). The
        slots of a server in ``down`` are not sent (``skipped``) and are answered at once as
        failed."""
        idx = np.asarray(ids, dtype=np.intp)
        self._begin(idx)
        flight = _Flight(BATCH, actions, resets, public)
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
            self._send(_Job(flight, server, group, self._numbers(group), 0))

    def resets(self, resets: dict[int, tuple[int | None, str | None]]) -> tuple[BatchReply, list[tuple[Server, list[int], RequestTimeout]]]:
        """Resets slots ``sorted(resets)`` (``{i: (seed, scenario_json)}``), one ``Batch``
        request per server, and waits for them (other requests in flight are read meanwhile
        and stay in flight or ready): their rows (row ``k`` is the ``k``-th of them) and the
        requests that timed out (see :meth:`failures`)."""
        ids = sorted(resets)
        self.launch(ids, resets, None, public=False)
        self.wait_for(ids)
        idx = np.asarray(ids, dtype=np.intp)
        return self.take(idx), self.failures(idx)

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

    def _numbers(self, group: list[int]) -> list[int]:
        """The sequence numbers of ``group``'s ops: a slot left uncertain is sent as if the
        lost op had been applied."""
        seq, unc = self.seq, self.uncertain
        if len(group) == 1:
            return [int(seq[group[0]]) + (1 if group[0] in unc else 0)]
        if not unc:
            return seq[group].tolist()
        return [int(seq[i]) + (1 if i in unc else 0) for i in group]

    def _encode(self, job: _Job) -> bytes:
        f, group = job.flight, job.group
        if f.kind == STEP:
            return encode_step(job.rid, self.sessions[group[0]], job.seqs[0], f.actions)
        if f.kind == RESET:
            seed, scenario = f.resets[group[0]]
            op = {"session": list(self.sessions[group[0]]), "seq": job.seqs[0], "seed": seed, "scenario_json": scenario}
            return wire.encode_request({"version": wire.PROTOCOL_VERSION, "id": job.rid, "body": {"Reset": op}})
        sess = [self.sessions[i] for i in group]
        acts = np.zeros((len(group), 3)) if f.actions is None else f.actions[group]
        local = {k: f.resets[i] for k, i in enumerate(group) if i in f.resets} if f.resets else None
        return encode_batch(job.rid, sess, job.seqs, acts, local)

    def _send(self, job: _Job) -> None:
        """Sends one try of ``job``: a ``Batch`` with a tracked handler (its reply comes
        through :meth:`wait`); a single ``Step`` or ``Reset`` is waited for here (the
        callback handler cost about 0.2 ms more a step)."""
        job.rid = self.conn.next_id()
        failed = None
        if job.flight.kind != BATCH:
            try:
                ok, err = job.server.first_reply(job.server.send(self._encode(job), self.per_try))
            except Exception as e:  # nothing was sent: the op is refused with the error
                failed = e
            if failed is None:
                self._answered(job, ok, err)
            else:
                self._refused(job, failed)
            return
        token = next(self._tokens)
        self._jobs[token] = job
        job.deadline = time.monotonic() + self.per_try
        try:
            job.server.send(self._encode(job), self.per_try, handler=self.conn.tracked(token))
        except Exception as e:  # nothing was sent: the ops are refused with the error
            failed = e
        if failed is not None:
            del self._jobs[token]
            self._refused(job, failed)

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
        """The first ``n`` ready slots of public launches, in the order they were answered,
        then sorted; they are :data:`IDLE` again."""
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
        slot ``idx[k]`` (the dict fields keyed by ``k`` too)."""
        r = self.rows
        if len(idx) == len(self.state):  # every row (idx is sorted, without repeats)
            return BatchReply(**{name: getattr(r, name).copy() for name in _ROW_FIELDS}, **{name: dict(getattr(r, name)) for name in _DICT_FIELDS})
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
        """The timed-out requests of slots ``idx``, each once, in the order of their first
        slot: ``(server, group, RequestTimeout)``."""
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
        """Slots that began an episode outside a ``Batch`` (a create): ready at once, as
        resets with ``(obs, task)``."""
        if not done:
            return
        ids = sorted(done)
        self._begin(np.asarray(ids, dtype=np.intp))
        self._clear(ids)
        for i in ids:
            self.rows.kind[i] = WAS_RESET
            self.rows.resets[i] = done[i]
        self._done(_Flight(BATCH, None, {}, True), ids)

    # -- the exactly-once rule ---------------------------------------------------------------

    def _settle(self, i: int, sent: int, e: Exception | None) -> bool:
        """Slot ``i``'s op, sent with number ``sent``, was answered: applied (``e`` is
        ``None``) or refused with ``e``. Counts it; ``True`` when the op must be sent again
        with the slot's number (the lost op it was sent after was not applied)."""
        if i in self.uncertain and sent == self.seq[i] + 1:
            if e is None or isinstance(e, PASSED_SEQUENCE_CHECK):
                # The lost op was applied (and this one too, if it was not refused).
                self.seq[i] = sent + (1 if e is None else 0)
                self.uncertain.discard(i)
            elif isinstance(e, SequenceMismatch):
                self.uncertain.discard(i)
                return True
            # Else refused before the sequence check: still not known.
            return False
        if e is None:
            self.seq[i] = sent + 1
        return False

    def _lost(self, job: _Job) -> None:
        """Every op of ``job`` may or may not have been applied."""
        self.uncertain.update(job.group)

    def _complete(self, token: int, ok: bytes | None, err: bytes | None) -> None:
        """The end of a tracked try (see :meth:`_answered`)."""
        job = self._jobs.pop(token, None)
        if job is not None:  # else a try already counted as timed out
            self._answered(job, ok, err)

    def _answered(self, job: _Job, ok: bytes | None, err: bytes | None) -> None:
        """The end of a try, with reply ``ok`` or error reply ``err`` (both ``None``: no
        reply): its ops counted and their results stored, or the try sent again."""
        server, group, seqs, f = job.server, job.group, job.seqs, job.flight
        # What went wrong is handled after the ``try`` (a retry sent from within an
        # ``except`` would carry the timeout as its errors' context).
        timed_out, refused, lost = False, None, None
        try:
            payload = server.outcome(ok, err, self.per_try)
            if f.kind == BATCH:
                r = decode_batch(payload, job.rid, len(group), self.obs_dim)
            elif f.kind == STEP:
                r = decode_step(payload, job.rid)
            else:
                b = Server._body(payload, job.rid)["Reset"]
                r = (np.asarray(b["obs"]), b["task"])
        except RequestTimeout:
            timed_out = True
        except ServerError as e:  # an error reply: to the whole batch, or to the one op
            refused = e
        except ProtocolError as e:  # no answer: it may have been applied
            lost = e
        except wire.WireError as e:
            lost = ProtocolError(f"malformed reply from {server.key}: {e}")
        if refused is not None:
            self._refused(job, refused)
            return
        if lost is not None:
            self._lost(job)
            self._refused(job, lost)
            return
        if timed_out:
            if job.attempt < self.conn.retries:
                # The same ops with the same numbers: the server applies them once.
                job.attempt += 1
                self._send(job)
                return
            self._lost(job)
            e = server.timeout_error(self.conn.timeout)
            if f.kind != BATCH:
                self._finish_one(f, None, e)
                return
            failure = (server, group, e)
            for i in group:
                self.failed[i] = failure
            self._clear(group)
            self._done(f, group)
            return
        if f.kind != BATCH:
            self._settle(group[0], seqs[0], None)
            self._finish_one(f, r, None)
            return
        if not r.errors and (not self.uncertain or self.uncertain.isdisjoint(group)):
            # The common case, every row applied: the rows are copied as arrays (a Python
            # loop over the rows was a third of a large batch's time).
            idx = np.asarray(group, dtype=np.intp)
            self.seq[idx] = np.asarray(seqs, dtype=np.int64) + 1
            self._take_rows(r, idx, group)
            self._done(f, group)
            return
        again, done = [], []
        for k, i in enumerate(group):
            if self._settle(i, seqs[k], r.errors.get(k)):
                again.append(i)
                continue
            self._take_row(r, k, i)
            done.append(i)
        if done:
            self._done(f, done)
        if again:
            self._send(_Job(f, server, again, self._numbers(again), job.attempt))

    def _refused(self, job: _Job, e: Exception) -> None:
        """The whole request refused with ``e`` (an error reply, an error sending it, or a
        reply that is no answer): each op counted as refused."""
        again = [i for k, i in enumerate(job.group) if self._settle(i, job.seqs[k], e)]
        if again:
            self._send(_Job(job.flight, job.server, again, self._numbers(again), job.attempt))
        rest = [i for i in job.group if i not in again]
        if not rest:
            return
        if job.flight.kind != BATCH:
            self._finish_one(job.flight, None, e)
            return
        self._clear(rest)
        for i in rest:
            self.rows.errors[i] = e
            self.whole.add(i)
        self._done(job.flight, rest)

    @staticmethod
    def _finish_one(f: _Flight, result, error) -> None:
        f.result, f.error, f.done = result, error, True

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

    def _take_rows(self, r: BatchReply, idx: np.ndarray, group: list[int]) -> None:
        """Every row of ``r`` into rows ``idx`` (``group``) of :attr:`rows` (``r`` has no
        errors)."""
        out = self.rows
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


__all__ = ["BATCH", "END_GRACE_S", "Engine", "IDLE", "IN_FLIGHT", "PASSED_SEQUENCE_CHECK", "READY", "RESET", "STEP"]
