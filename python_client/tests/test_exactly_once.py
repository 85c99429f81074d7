"""Exactly-once steps over a real server, for the single env and the vector env (its
``step`` and its ``send``/``recv``; all go through ``transport.engine``): a step whose
reply does not come in time is sent again with the same sequence number and applied once;
a timeout that outlasts every try raises a typed ``RequestTimeout`` naming the server, and
the next request finds out from the server whether the lost one was applied."""

from __future__ import annotations

import pathlib
import signal
import time

import numpy as np
import pytest

from excavator_gym import ExcavatorEnv, ExcavatorVectorEnv, RequestTimeout, ServerUnavailable
from excavator_gym import errors as E


def _stop(proc) -> None:
    """SIGSTOP the server and wait until every one of its threads has stopped (the signal
    is delivered asynchronously: on a loaded machine the server could otherwise answer
    one more query first)."""
    proc.send_signal(signal.SIGSTOP)
    tasks = pathlib.Path(f"/proc/{proc.pid}/task")
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        states = []
        for t in tasks.iterdir():
            try:
                states.append((t / "stat").read_text().rsplit(")", 1)[1].split()[0])
            except FileNotFoundError:  # a thread that has just exited
                pass
        if states and all(st in ("T", "t") for st in states):
            return
        time.sleep(0.001)
    raise RuntimeError("the server did not stop")


def _freeze_until_retried(server, proc):
    """SIGSTOP the server now, and SIGCONT it as soon as the client has sent its retry
    (``server.send`` called a second time): the first try has then certainly timed out,
    and the server, thawed, handles both queued queries (the lost replies of a real
    network) whatever the load on the machine. Returns the list of sends seen."""
    sent = []
    plain = server.send

    def send(payload, timeout=None, handler=None):
        handle = plain(payload, timeout, handler)
        sent.append(payload)
        if len(sent) == 2:
            proc.send_signal(signal.SIGCONT)
            server.send = plain
        return handle

    _stop(proc)
    server.send = send
    return sent


def _actions(n):
    rng = np.random.default_rng(3)
    return rng.uniform(-0.5, 0.5, size=(n, 3)).astype(np.float32)


def test_a_step_retried_after_a_timeout_is_applied_once(fresh_server):
    # timeout 2 s, 1 retry: each try waits 1 s. The server is frozen until the retry is sent,
    # so the first try times out, the retry is queued behind it, and both are handled after
    # the thaw: the step is applied once, the retry answered from the server's cache.
    env = ExcavatorEnv(endpoint=fresh_server.endpoint, server_id=fresh_server.server_id, mode="direct", timeout=2.0, scenario="gravel-0")
    ref = ExcavatorEnv(endpoint=fresh_server.endpoint, server_id=fresh_server.server_id, mode="direct", scenario="gravel-0")
    env.reset(seed=5)
    ref.reset(seed=5)
    acts = _actions(30)
    for k in range(30):
        if k in (10, 20):
            sent = _freeze_until_retried(env.server, fresh_server.proc)
            t0 = time.monotonic()
            o, r, *_ = env.step(acts[k])
            took = time.monotonic() - t0
            # The retry: the same step with the same sequence number (bytes 4-12 are the id).
            assert len(sent) == 2 and sent[0][:4] == sent[1][:4] and sent[0][12:] == sent[1][12:]
            assert took >= 1.0, f"the first try timed out ({took:.2f} s)"
        else:
            o, r, *_ = env.step(acts[k])
        ro, rr, *_ = ref.step(acts[k])
        assert np.array_equal(o, ro) and r == rr, f"step {k}: applied exactly once"
    assert env._engine.seq[0] == 30, "30 steps after the create"
    # The server agrees: with the reference closed, the only session on this fresh server
    # is the retried one, and it applied each of the 30 steps once (a step applied twice
    # would show 31 steps, a lost one 29).
    ref.close()
    assert [(x["steps"], x["seq"]) for x in env.server.list_sessions()] == [(30, 30)]
    env.close()


def test_a_timeout_is_a_typed_server_unavailable_naming_the_server_and_is_resolved(fresh_server):
    env = ExcavatorEnv(endpoint=fresh_server.endpoint, server_id=fresh_server.server_id, mode="direct", timeout=1.0, scenario="free-p30")
    ref = ExcavatorEnv(endpoint=fresh_server.endpoint, server_id=fresh_server.server_id, mode="direct", scenario="free-p30")
    env.reset(seed=1)
    ref.reset(seed=1)
    acts = _actions(12)
    for k in range(5):
        env.step(acts[k])
        ref.step(acts[k])
    # Frozen until the step has raised: every try times out whatever the machine's load.
    _stop(fresh_server.proc)
    t0 = time.monotonic()
    try:
        with pytest.raises(RequestTimeout) as e:
            env.step(acts[5])
        took = time.monotonic() - t0
    finally:
        fresh_server.proc.send_signal(signal.SIGCONT)
    assert isinstance(e.value, ServerUnavailable) and isinstance(e.value, TimeoutError)
    assert e.value.server_id == fresh_server.server_id and fresh_server.server_id in str(e.value)
    assert e.value.key == f"excavator/v1/{fresh_server.server_id}/rpc"
    # Both tries waited (0.5 s each), and it raised rather than hung (a bound far above
    # the timeout: no wall-clock race on a loaded machine).
    assert 1.0 <= took < 10.0, f"raised after the timeout ({took:.2f} s)"
    # The lost step was applied once by the thawed server (its queued query); the next
    # step learns that from the sequence number and does not apply it again.
    ref.step(acts[5])
    for k in range(6, 12):
        o, r, *_ = env.step(acts[k])
        ro, rr, *_ = ref.step(acts[k])
        assert np.array_equal(o, ro) and r == rr, f"step {k}"
    env.close()
    ref.close()


def test_a_mismatched_sequence_number_is_a_typed_error(server):
    env = ExcavatorEnv(endpoint=server.endpoint, server_id=server.server_id, mode="direct")
    env.reset(seed=0)
    env.step(np.zeros(3, np.float32))
    env._engine.seq[0] += 5  # the client's count goes wrong
    with pytest.raises(E.SequenceMismatch, match="at seq 1") as info:
        env.step(np.zeros(3, np.float32))
    # The session's number comes in a structured field (protocol 3), not only in the text.
    assert info.value.expected_seq == 1
    env.close()


def test_every_new_error_kind_maps_to_its_class():
    for k in ("SequenceMismatch", "LimitExceeded", "ReplyTooLarge", "Internal", "Unavailable", "QuotaExceeded"):
        e = E.server_error(k, "x")
        assert type(e).__name__ == k and isinstance(e, E.ServerError)


def test_hostile_scenarios_are_refused_with_typed_errors(server):
    for scenario, cls in (
        ({"plant": {"integrator": {"control_period_s": 1e-9}}}, E.InvalidScenario),
        ({"plant": {"hydraulics": {"bulk_modulus_pa": 1e15}}}, E.LimitExceeded),
        ({"line": {"duration_s": 3600, "ramp_s": 10}}, E.LimitExceeded),
        ({"name": "x" * 100_000}, E.LimitExceeded),
    ):
        env = ExcavatorEnv(endpoint=server.endpoint, server_id=server.server_id, mode="direct", scenario=scenario)
        with pytest.raises(cls):
            env.reset(seed=0)
        env.close()


# -- the vector env -------------------------------------------------------------------------


def _vector_pair(fresh_server, n, timeout, **kw):
    """A vector env with the given timeout and a reference with the default one, on the
    same server (each its own client: ``list_sessions`` shows each its own sessions)."""
    kw = dict(endpoint=fresh_server.endpoint, server_id=fresh_server.server_id, scenario="gravel-0", mode="direct", **kw)
    return ExcavatorVectorEnv(n, timeout=timeout, **kw), ExcavatorVectorEnv(n, **{k: v for k, v in kw.items() if k != "batch_size"})


def _assert_typed_timeout(e, fresh_server, timeout):
    assert isinstance(e, ServerUnavailable) and isinstance(e, TimeoutError)
    assert e.server_id == fresh_server.server_id and fresh_server.server_id in str(e)
    assert e.key == f"excavator/v1/{fresh_server.server_id}/rpc" and e.timeout_s == timeout


def _wait_for_steps(venv, want: dict[int, int]) -> None:
    """Waits until the thawed server has applied the queued lost batch: sub-environment
    ``i``'s session shows ``want[i]`` steps (so what the client resolves next is
    deterministic)."""
    deadline = time.monotonic() + 10.0
    while True:
        steps = {bytes(x["session"]): x["steps"] for x in venv.servers[0].list_sessions()}
        if all(steps[venv._sessions[i]] == w for i, w in want.items()):
            return
        assert time.monotonic() < deadline, f"the thawed server did not apply the lost batch: {steps}"
        time.sleep(0.01)


def _server_seqs(venv) -> list[int]:
    seqs = {bytes(x["session"]): x["seq"] for x in venv.servers[0].list_sessions()}
    return [seqs[sid] for sid in venv._sessions]


def test_a_vector_step_retried_after_a_timeout_is_applied_once_to_every_sub_environment(fresh_server):
    # timeout 2 s, 1 retry: each try waits 1 s. The server is frozen until the retry is
    # sent, so the whole batch's first try times out and the retry (the same ops, the same
    # sequence numbers) is queued behind it: the server applies the batch once and answers
    # the retry from its cache. Every sub-environment stays the reference's, bit for bit.
    n, T = 3, 12
    venv, ref = _vector_pair(fresh_server, n, 2.0)
    acts = np.random.default_rng(7).uniform(-0.5, 0.5, size=(T, n, 3)).astype(np.float32)
    o, _ = venv.reset(seed=5)
    assert np.array_equal(o, ref.reset(seed=5)[0])
    for t in range(T):
        if t in (4, 9):
            sent = _freeze_until_retried(venv.servers[0], fresh_server.proc)
            t0 = time.monotonic()
            o, r, te, tr, info = venv.step(acts[t])
            assert time.monotonic() - t0 >= 1.0, "the first try timed out"
            assert len(sent) == 2 and sent[0][:4] == sent[1][:4] and sent[0][12:] == sent[1][12:], "the retry is the same batch"
            assert "server_unavailable" not in info
        else:
            o, r, te, tr, info = venv.step(acts[t])
        ro, rr, rte, rtr, _ = ref.step(acts[t])
        assert np.array_equal(o, ro) and np.array_equal(r, rr) and np.array_equal(te, rte) and np.array_equal(tr, rtr), f"step {t}"
    # The client and the server agree that each session applied each of the T steps once.
    assert venv._engine.seq.tolist() == [T] * n and not venv._engine.uncertain
    ref.close()
    assert [(x["steps"], x["seq"]) for x in venv.servers[0].list_sessions()] == [(T, T)] * n
    venv.close()


def test_a_vector_step_timed_out_on_every_try_is_a_typed_error_and_the_reset_resolves_it(fresh_server):
    # timeout 1 s: both tries (0.5 s each) of a batch time out while the server is frozen,
    # so step raises the typed RequestTimeout and the sessions are left uncertain. The
    # thawed server applies the queued batch once. The reset after it is sent as if the
    # lost step had been applied: it was, so it is applied at once; sent with the old
    # numbers, the server would refuse it (SequenceMismatch).
    n, k, M = 3, 5, 6
    venv, ref = _vector_pair(fresh_server, n, 1.0)
    acts = np.random.default_rng(11).uniform(-0.5, 0.5, size=(k + 1 + M, n, 3)).astype(np.float32)
    venv.reset(seed=2)
    ref.reset(seed=2)
    for t in range(k):
        assert np.array_equal(venv.step(acts[t])[0], ref.step(acts[t])[0])
    _stop(fresh_server.proc)
    t0 = time.monotonic()
    try:
        with pytest.raises(RequestTimeout) as e:
            venv.step(acts[k])
        took = time.monotonic() - t0
    finally:
        fresh_server.proc.send_signal(signal.SIGCONT)
    _assert_typed_timeout(e.value, fresh_server, 1.0)
    assert 1.0 <= took < 10.0, f"raised after both tries ({took:.2f} s)"
    assert venv._engine.uncertain == set(range(n)) and venv._engine.seq.tolist() == [k] * n
    _wait_for_steps(venv, {i: k + 1 for i in range(n)})
    # Until the reset the server is skipped: nothing is sent.
    o, r, te, tr, info = venv.step(acts[k])
    assert info["server_unavailable"].all() and tr.all() and not r.any()
    o, _ = venv.reset(seed=9)
    assert np.array_equal(o, ref.reset(seed=9)[0])
    for t in range(k + 1, k + 1 + M):
        assert np.array_equal(venv.step(acts[t])[0], ref.step(acts[t])[0]), f"step {t}"
    # Exactly once: k steps, the lost one, the reset, M steps.
    want = k + 1 + 1 + M
    assert venv._engine.seq.tolist() == [want] * n and not venv._engine.uncertain
    assert _server_seqs(venv) == [want] * n
    ref.close()
    venv.close()


def test_an_async_batch_timed_out_on_every_try_is_a_typed_error_and_the_async_reset_resolves_it(fresh_server):
    # As above through send/recv, in two groups of 2: one group's batch is lost while the
    # other group is idle; recv raises the typed RequestTimeout for it, and the async_reset
    # after the thaw resolves the lost group and resets the other one plainly.
    n, k, M = 4, 4, 5
    venv, ref = _vector_pair(fresh_server, n, 1.0, batch_size=2)
    acts = np.random.default_rng(13).uniform(-0.5, 0.5, size=(k + 1 + M, n, 3)).astype(np.float32)

    def round_trip(t):
        # Sends both groups, receives both; every row equals the reference's step t.
        want = ref.step(acts[t])[0]
        venv.send(acts[t][ids_a], ids_a)
        venv.send(acts[t][ids_b], ids_b)
        for _ in range(2):
            o, r, te, tr, info = venv.recv()
            assert all(np.array_equal(o[j], want[i]) for j, i in enumerate(info["env_id"])), f"step {t}"

    want0, _ = ref.reset(seed=4)
    venv.async_reset(seed=4)
    got = {}
    for _ in range(2):
        o, *_, info = venv.recv()
        got.update({int(i): o[j] for j, i in enumerate(info["env_id"])})
    assert all(np.array_equal(got[i], want0[i]) for i in range(n))
    ids_a, ids_b = np.array([0, 1]), np.array([2, 3])
    for t in range(k):
        round_trip(t)
    _stop(fresh_server.proc)
    t0 = time.monotonic()
    try:
        venv.send(acts[k][ids_a], ids_a)
        with pytest.raises(RequestTimeout) as e:
            venv.recv()
        took = time.monotonic() - t0
    finally:
        fresh_server.proc.send_signal(signal.SIGCONT)
    _assert_typed_timeout(e.value, fresh_server, 1.0)
    assert 1.0 <= took < 10.0, f"raised after both tries ({took:.2f} s)"
    assert venv._engine.uncertain == {0, 1}
    _wait_for_steps(venv, {0: k + 1, 1: k + 1, 2: k, 3: k})
    want, _ = ref.reset(seed=10)
    venv.async_reset(seed=10)
    got = {}
    for _ in range(2):
        o, *_, info = venv.recv()
        got.update({int(i): o[j] for j, i in enumerate(info["env_id"])})
    assert all(np.array_equal(got[i], want[i]) for i in range(n))
    for t in range(k + 1, k + 1 + M):
        round_trip(t)
    # Exactly once: k steps after the create, the lost one for group a, the async reset,
    # M steps.
    want_seq = [k + 1 + 1 + M] * 2 + [k + 1 + M] * 2
    assert venv._engine.seq.tolist() == want_seq and not venv._engine.uncertain
    assert _server_seqs(venv) == want_seq
    ref.close()
    venv.close()


def test_a_vector_step_lost_on_the_way_there_is_not_applied_and_the_reset_finds_out(fresh_server):
    # The batch is sent where no server answers (the query ends with no reply, as a lost
    # request): every try fails, typed, and nothing was applied. The reset after it is sent
    # as if the lost step had been applied; the server refuses that (SequenceMismatch), and
    # the reset is sent again at once with the old numbers and applied once.
    n, k, M = 3, 3, 4
    venv, ref = _vector_pair(fresh_server, n, 1.0)
    acts = np.random.default_rng(17).uniform(-0.5, 0.5, size=(k + 1 + M, n, 3)).astype(np.float32)
    venv.reset(seed=6)
    ref.reset(seed=6)
    for t in range(k):
        assert np.array_equal(venv.step(acts[t])[0], ref.step(acts[t])[0])
    server = venv.servers[0]
    key, server.key = server.key, "excavator/v1/nobody/rpc"
    try:
        with pytest.raises(RequestTimeout) as e:
            venv.step(acts[k])
    finally:
        server.key = key
    assert e.value.server_id == fresh_server.server_id
    assert venv._engine.uncertain == set(range(n))
    o, _ = venv.reset(seed=12)
    assert np.array_equal(o, ref.reset(seed=12)[0])
    for t in range(k + 1, k + 1 + M):
        assert np.array_equal(venv.step(acts[t])[0], ref.step(acts[t])[0]), f"step {t}"
    # Exactly once: k steps, the reset, M steps (the lost step never reached the server).
    want = k + 1 + M
    assert venv._engine.seq.tolist() == [want] * n and not venv._engine.uncertain
    assert _server_seqs(venv) == [want] * n
    ref.close()
    venv.close()
