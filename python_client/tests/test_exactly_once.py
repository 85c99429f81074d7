"""Exactly-once steps over a real server: a step whose reply does not come in time is
sent again with the same sequence number and applied once; a timeout that outlasts every
try raises a typed ``RequestTimeout`` naming the server, and the next step finds out from
the server whether the lost one was applied."""

from __future__ import annotations

import pathlib
import signal
import time

import numpy as np
import pytest

from excavator_gym import ExcavatorEnv, RequestTimeout, ServerUnavailable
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

    def send(payload, timeout=None):
        handle = plain(payload, timeout)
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
    sid = env._session
    assert env.server.seq[sid] == 30, "30 steps after the create"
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
    sid = env._session
    env.server.seq[sid] += 5  # the client's count goes wrong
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
