"""ExcavatorVectorEnv against real server processes."""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import excavator_gym
from excavator_gym import ExcavatorEnv, ExcavatorVectorEnv
from excavator_gym import errors as E
from excavator_gym.transport.client import Connection
from excavator_gym.transport.observation_layout import OBSERVATION

from conftest import ServerProcess, reset_until_reconnected

OBS_DIM = len(OBSERVATION)


def test_make_vec_returns_the_batched_env(server):
    env = gym.make_vec(excavator_gym.ENV_ID, num_envs=4, vectorization_mode="vector_entry_point", endpoint=server.endpoint, mode="residual")
    u = env.unwrapped if hasattr(env, "unwrapped") else env
    assert isinstance(u, ExcavatorVectorEnv)
    assert u.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert env.observation_space.shape == (4, OBS_DIM) and env.observation_space.dtype == np.float32
    assert env.action_space.shape == (4, 3)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (4, OBS_DIM) and obs.dtype == np.float32
    assert env.observation_space.contains(obs)
    env.close()


def test_sub_environments_equal_single_envs_with_the_same_seeds(server):
    n = 3
    venv = ExcavatorVectorEnv(n, endpoint=server.endpoint, server_id=server.server_id, mode="residual", scenario=["free-0", "gravel-p30", {"preset": "free-m30", "payload_kg": 300}])
    singles = [ExcavatorEnv(endpoint=server.endpoint, server_id=server.server_id, mode="residual", scenario=s) for s in venv.scenarios]
    vo, _ = venv.reset(seed=10)
    so = [e.reset(seed=10 + i)[0] for i, e in enumerate(singles)]
    assert np.array_equal(vo, np.stack(so))
    rng = np.random.default_rng(1)
    for _ in range(150):
        a = rng.uniform(-0.3, 0.3, size=(n, 3)).astype(np.float32)
        vo, vr, vte, vtr, info = venv.step(a)
        for i, e in enumerate(singles):
            o, r, te, tr, inf = e.step(a[i])
            assert np.array_equal(vo[i], o) and vr[i] == r and vte[i] == te and vtr[i] == tr
            assert info["vertical_error_m"][i] == inf["vertical_error_m"]
    venv.close()
    for e in singles:
        e.close()


def test_the_ground_figures_and_the_surface_ahead_in_infos(server):
    # A cut with the surface observation on beside free space: each sub-environment's
    # infos carry the figures its single env's info does (the batch read item by item
    # where a step carries the surface values, in one pass where none does).
    from excavator_gym.transport.fast import SOIL_FIELDS

    scenarios = [{"preset": "cut-gravel-10", "observation": {"surface_ahead": True}}, "free-0"]
    venv = ExcavatorVectorEnv(2, endpoint=server.endpoint, server_id=server.server_id, mode="residual", scenario=scenarios)
    singles = [ExcavatorEnv(endpoint=server.endpoint, server_id=server.server_id, mode="residual", scenario=s) for s in venv.scenarios]
    venv.reset(seed=3)
    for i, e in enumerate(singles):
        e.reset(seed=3 + i)
    for _ in range(50):
        a = np.zeros((2, 3), dtype=np.float32)
        info = venv.step(a)[4]
        single = [e.step(a[i])[4] for i, e in enumerate(singles)]
        for f in SOIL_FIELDS:
            assert [info[f][i] for i in range(2)] == [s[f] for s in single], f
        assert list(info["_surface_ahead"]) == [True, False]
        assert np.array_equal(info["surface_ahead"][0], single[0]["surface_ahead"])
    assert info["soil_cut_m3"][0] > 0.0 and info["soil_cut_m3"][1] == 0.0
    venv.close()
    for e in singles:
        e.close()


def test_next_step_autoreset(server):
    # Sub-env 0 follows the baseline to its truncation (900 steps); sub-env 1 pushes a full
    # residual against a 2 cm tracking limit and terminates early.
    tight = {"preset": "free-0", "limits": {"max_tracking_error_m": 0.02}}
    venv = ExcavatorVectorEnv(2, endpoint=server.endpoint, server_id=server.server_id, mode="residual", scenario=["free-0", tight])
    venv.reset(seed=0)
    a = np.zeros((2, 3), np.float32)
    a[1] = [-1.0, 1.0, 1.0]
    done_at = [None, None]
    for k in range(1000):
        obs, rew, term, trunc, info = venv.step(a)
        for i in range(2):
            if done_at[i] is None and (term[i] or trunc[i]):
                done_at[i] = (k, bool(term[i]), bool(trunc[i]))
                if term[i]:
                    assert "from its reference" in info["termination"][i]
            elif done_at[i] is not None and done_at[i][1] != "reset" and done_at[i][0] == k - 1:
                # The step after the end: a reset, not a step.
                assert rew[i] == 0.0 and not term[i] and not trunc[i]
                assert not info["_vertical_error_m"][i]
                assert obs[i][35] == 0.0  # progress starts again
                done_at[i] = (k, "reset")
        if all(d is not None and d[1] == "reset" for d in done_at):
            break
    assert done_at[0] == (900, "reset"), done_at
    assert done_at[1][1] == "reset" and done_at[1][0] < 900
    # After the autoreset the sub-environment steps normally again.
    obs, rew, term, trunc, info = venv.step(np.zeros((2, 3), np.float32))
    assert info["_vertical_error_m"].all()
    venv.close()


def test_bad_actions_raise_and_change_no_sub_environment(server):
    venv = ExcavatorVectorEnv(3, endpoint=server.endpoint, server_id=server.server_id, mode="direct")
    twin = ExcavatorVectorEnv(3, endpoint=server.endpoint, server_id=server.server_id, mode="direct")
    venv.reset(seed=4)
    twin.reset(seed=4)
    good = np.full((3, 3), 0.2, np.float32)
    for bad, exc, text in [
        (np.zeros((2, 3)), E.InvalidAction, "shape"),
        (np.zeros(9), E.InvalidAction, "shape"),
        (np.where(np.eye(3, dtype=bool), np.nan, 0.2), E.NonFiniteAction, "sub-environment 0"),
        (np.array([[0.2] * 3, [0.2, 0.2, -1.01], [0.2] * 3]), E.ActionOutOfRange, "sub-environment 1"),
    ]:
        with pytest.raises(exc, match=text):
            venv.step(bad)
    assert np.array_equal(venv.step(good)[0], twin.step(good)[0])
    venv.close()
    twin.close()


def test_spreads_sessions_over_two_servers():
    a, b = ServerProcess().start(), ServerProcess().start()
    try:
        venv = ExcavatorVectorEnv(6, endpoint=[a.endpoint, b.endpoint], mode="residual")
        assert sorted(s.server_id for s in venv.servers) == sorted([a.server_id, b.server_id])
        obs, _ = venv.reset(seed=0)
        for _ in range(20):
            obs, *_ = venv.step(np.zeros((6, 3), np.float32))
        # ListSessions shows the vector env (one client) its own sessions on each server.
        by_id = {s.server_id: s for s in venv.servers}
        counts = [len(by_id[s.server_id].list_sessions()) for s in (a, b)]
        assert counts == [3, 3]
        sessions = [(by_id[s.server_id], bytes(x["session"])) for s in (a, b) for x in by_id[s.server_id].list_sessions()]
        # Each sub-environment equals a single env on whichever server holds it.
        single = ExcavatorEnv(endpoint=a.endpoint, server_id=a.server_id, mode="residual")
        o, _ = single.reset(seed=5)
        for _ in range(20):
            o, *_ = single.step(np.zeros(3, np.float32))
        assert np.array_equal(obs[5], o)
        single.close()
        venv.close()
        # Every one of them was closed: another client naming it gets UnknownSession.
        conn = Connection([a.endpoint, b.endpoint])
        for server, sid in sessions:
            with pytest.raises(E.UnknownSession):
                conn.server(server.server_id).request({"Close": {"session": list(sid)}})
        conn.close()
    finally:
        a.stop()
        b.stop()


def test_a_reset_recovers_after_a_server_restart(fresh_server):
    from excavator_gym import ServerUnavailable

    venv = ExcavatorVectorEnv(3, endpoint=fresh_server.endpoint, server_id=fresh_server.server_id, mode="residual", timeout=1.0)
    venv.reset(seed=0)
    venv.step(np.zeros((3, 3), np.float32))
    fresh_server.kill()
    with pytest.raises(ServerUnavailable):
        venv.step(np.zeros((3, 3), np.float32))
    restarted = ServerProcess(port=fresh_server.port, server_id=fresh_server.server_id).start()
    try:
        obs, _ = reset_until_reconnected(venv, seed=0)
        twin = ExcavatorVectorEnv(3, endpoint=restarted.endpoint, server_id=restarted.server_id, mode="residual")
        assert np.array_equal(obs, twin.reset(seed=0)[0])
        a = np.full((3, 3), 0.1, np.float32)
        assert np.array_equal(venv.step(a)[0], twin.step(a)[0])
        # The restarted server holds the 3 new sessions of each client, none of the old.
        assert len(venv.servers[0].list_sessions()) == 3
        assert len(twin.servers[0].list_sessions()) == 3
        twin.close()
        venv.close()
    finally:
        restarted.stop()


def test_more_sessions_than_the_servers_heavy_queue(server):
    """A vector env larger than the server's heavy request queue (64 creates waiting at
    most) still resets: creates go in waves and a create refused as Unavailable is sent
    again (before, 68 creates in flight made train_residual's first reset fail)."""
    n = 150
    venv = ExcavatorVectorEnv(n, endpoint=server.endpoint, server_id=server.server_id, mode="residual")
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (n, OBS_DIM)
    obs, rew, term, trunc, _ = venv.step(np.zeros((n, 3)))
    assert not term.any() and not trunc.any()
    venv.close()


def test_more_sub_environments_than_the_session_quota_raise_quota_exceeded_before_any_create():
    s = ServerProcess(extra=["--max-sessions-per-client", "4"]).start()
    try:
        venv = ExcavatorVectorEnv(6, endpoint=s.endpoint, server_id=s.server_id, mode="direct")
        assert venv.servers[0].spec.max_sessions_per_client == 4
        with pytest.raises(E.QuotaExceeded, match="at most 4 sessions.*needs 6"):
            venv.reset(seed=0)
        # Nothing was created (the check is the spec's, before any request).
        assert venv.servers[0].list_sessions() == []
        venv.close()
    finally:
        s.stop()


def test_a_quota_refusal_from_the_server_is_raised_with_the_limits_not_retried():
    s = ServerProcess(extra=["--max-sessions-per-client", "4"]).start()
    try:
        venv = ExcavatorVectorEnv(3, endpoint=s.endpoint, server_id=s.server_id, mode="direct")
        server = venv.servers[0]
        # Two sessions of the same client that the vector env does not know of: the spec
        # check passes (3 <= 4), the server refuses the fourth and fifth session.
        mine = [server.create("", "Direct", k)[0] for k in range(2)]
        t0 = time.monotonic()
        with pytest.raises(E.QuotaExceeded, match="max_sessions_per_client 4, max_in_flight_per_client 32"):
            venv.reset(seed=0)
        # At once, not after a retry loop up to the timeout.
        assert time.monotonic() - t0 < venv._conn.timeout / 2
        # The sessions this reset created were closed again: only the two remain.
        assert sorted(bytes(x["session"]) for x in server.list_sessions()) == sorted(mine)
        venv.close()
    finally:
        s.stop()


def test_creates_in_flight_stay_below_the_servers_in_flight_cap():
    # A cap of 4 requests in flight: the env keeps 2 creates in flight, and 12 sessions are
    # created without a refusal (32 in flight at once would get 28 QuotaExceeded).
    s = ServerProcess(extra=["--max-in-flight-per-client", "4"]).start()
    try:
        venv = ExcavatorVectorEnv(12, endpoint=s.endpoint, server_id=s.server_id, mode="direct")
        assert venv.servers[0].spec.max_in_flight_per_client == 4
        assert venv.creates_in_flight() == 2
        obs, _ = venv.reset(seed=0)
        assert obs.shape == (12, OBS_DIM)
        assert len(venv.servers[0].list_sessions()) == 12
        venv.step(np.zeros((12, 3), np.float32))
        venv.close()
    finally:
        s.stop()
    # The default cap (32): 16 in flight, below the old fixed 32 that filled it exactly.
    venv = ExcavatorVectorEnv.__new__(ExcavatorVectorEnv)
    venv.servers = [type("S", (), {"spec": type("Sp", (), {"max_in_flight_per_client": 32, "heavy_queue": 64})()})()]
    assert venv.creates_in_flight() == 16


def test_the_spec_publishes_the_declared_ranges(server):
    venv = ExcavatorVectorEnv(1, endpoint=server.endpoint, server_id=server.server_id, mode="direct")
    spec = venv.servers[0].spec
    g = spec.range_of("plant.mechanics.gravity_mps2")
    assert g.unit == "m/s^2" and g.contains(9.81) and not g.contains(1e9)
    # A value the spec refuses is refused by the server, naming the field.
    with pytest.raises(E.InvalidScenario, match="plant.mechanics.gravity_mps2"):
        venv.reset(seed=0, options={"scenario": {"plant": {"mechanics": {"gravity_mps2": 1e9}}}})
    assert len(spec.ranges) > 150 and all(r.unit for r in spec.ranges)
    venv.close()


# -- the asynchronous interface (async_reset / send / recv) ------------------------------------

TIGHT = {"preset": "free-0", "limits": {"max_tracking_error_m": 0.02}}
#: A full residual that takes a TIGHT episode past its tracking limit in about 30 steps.
PUSH = np.array([-1.0, 1.0, 1.0], np.float32)


def _same_step_results(a, b, skip=("env_id",)):
    """Two (obs, rewards, terminated, truncated, infos) tuples are equal bit for bit."""
    for x, y in zip(a[:4], b[:4]):
        assert x.dtype == y.dtype and np.array_equal(x, y)
    ia, ib = ({k: v for k, v in i.items() if k not in skip} for i in (a[4], b[4]))
    assert sorted(ia) == sorted(ib)
    for k in ia:
        if ia[k].dtype == object:
            assert all((p is None and q is None) or np.array_equal(p, q) for p, q in zip(ia[k], ib[k])), k
        else:
            assert ia[k].dtype == ib[k].dtype and np.array_equal(ia[k], ib[k]), k


@pytest.mark.parametrize("autoreset", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_async_with_one_batch_of_all_is_the_sync_step_bit_for_bit(server, autoreset):
    # Terminations (TIGHT), client truncations (40 steps) and their automatic resets: the
    # async path with batch_size = num_envs returns what step returns, bit for bit.
    n = 6
    scen = ["free-0", TIGHT, "gravel-p30", {"preset": "cut-gravel-10", "observation": {"surface_ahead": True}}, TIGHT, "free-m30"]
    kw = dict(endpoint=server.endpoint, server_id=server.server_id, scenario=scen, max_episode_steps=40, autoreset_mode=autoreset, normalize=True, last_action=True)
    sync, asyn = ExcavatorVectorEnv(n, **kw), ExcavatorVectorEnv(n, batch_size=n, **kw)
    try:
        obs, _ = sync.reset(seed=9)
        asyn.async_reset(seed=9)
        o, r, te, tr, info = asyn.recv()
        assert info["env_id"].tolist() == list(range(n)) and np.array_equal(o, obs)
        assert not r.any() and not te.any() and not tr.any() and not info["_time_s"].any()
        rng = np.random.default_rng(4)
        ended = 0
        for _ in range(100):
            a = rng.uniform(-1, 1, size=(n, 3)).astype(np.float32)
            a[[1, 4]] = PUSH
            want = sync.step(a)
            asyn.send(a)  # the ids of the last recv: all of them
            got = asyn.recv()
            assert got[4]["env_id"].tolist() == list(range(n))
            _same_step_results(want, got)
            ended += int((want[2] | want[3]).sum())
        assert ended >= 12, "the run went through terminations and truncations"
        # And the sync step of the async env is the same engine: it goes on as the other.
        a = np.zeros((n, 3), np.float32)
        _same_step_results(sync.step(a), asyn.step(a))
    finally:
        sync.close()
        asyn.close()


def test_half_batches_pipeline_and_each_trajectory_is_the_sync_one(server):
    # 16 sub-environments in two groups of 8: each recv returns 8 distinct ids, the other
    # group is in flight meanwhile, every sub-environment advances, and each one's
    # trajectory (its own actions, by its own step count) is the sync run's bit for bit,
    # through the automatic resets of sub-environment 5 (the only one that ends, so the
    # autoreset seeds it draws do not depend on the order the groups are answered in).
    n, b, T = 16, 8, 80
    scen = ["gravel-p30"] * n
    scen[5] = TIGHT
    kw = dict(endpoint=server.endpoint, server_id=server.server_id, scenario=scen)
    rng = np.random.default_rng(7)
    acts = rng.uniform(-0.5, 0.5, size=(T, n, 3)).astype(np.float32)
    acts[:, 5] = PUSH
    sync = ExcavatorVectorEnv(n, **kw)
    o, _ = sync.reset(seed=21)
    want = [[(o[i], 0.0, False, False)] for i in range(n)]
    for t in range(T):
        o, r, te, tr, _ = sync.step(acts[t])
        for i in range(n):
            want[i].append((o[i], r[i], te[i], tr[i]))
    sync.close()
    assert sum(x[2] for x in want[5]) >= 2, "sub-environment 5 terminated and was reset"
    venv = ExcavatorVectorEnv(n, batch_size=b, **kw)
    try:
        venv.async_reset(seed=21)
        got = [[] for _ in range(n)]
        overlapped = 0
        while any(len(g) <= T for g in got):
            o, r, te, tr, info = venv.recv()
            ids = info["env_id"]
            assert ids.dtype.kind == "i" and len(set(ids.tolist())) == b == len(o) == len(r)
            assert (np.diff(ids) > 0).all()
            for k, i in enumerate(ids):
                got[i].append((o[k], r[k], te[k], tr[k]))
            # The other group is in flight (or answered) while this one's actions are made.
            overlapped += venv._engine.n_in_flight + venv._engine.n_ready == n - b
            steps = np.array([len(got[i]) - 1 for i in ids])
            if (steps < T).all():
                venv.send(acts[steps, ids], ids)
        assert [len(g) for g in got] == [T + 1] * n, "every sub-environment advanced, none ran ahead"
        # All but the last few recvs (once a group has finished; a group answered first may
        # have got a step or two ahead by then).
        assert overlapped >= 2 * T - 20, overlapped
        for i in range(n):
            for t, (w, g) in enumerate(zip(want[i], got[i])):
                assert np.array_equal(w[0], g[0]) and w[1:] == g[1:], f"sub-environment {i}, step {t}"
    finally:
        venv.close()


def test_async_misuse_raises_typed_errors_that_change_nothing(server):
    n = 8
    kw = dict(endpoint=server.endpoint, server_id=server.server_id, scenario="gravel-0", mode="direct")
    venv, twin = ExcavatorVectorEnv(n, batch_size=4, **kw), ExcavatorVectorEnv(n, **kw)
    try:
        with pytest.raises(gym.error.ResetNeeded):
            venv.send(np.zeros((4, 3)), [0, 1, 2, 3])
        with pytest.raises(ValueError, match="batch_size"):
            ExcavatorVectorEnv(n, batch_size=9, **kw)
        venv.reset(seed=2)
        twin.reset(seed=2)
        with pytest.raises(E.NothingInFlight, match="0 are sent"):
            venv.recv()
        with pytest.raises(E.InvalidEnvIds, match="no"):
            venv.send(np.zeros((4, 3)))  # no recv yet: no ids to default to
        venv.async_reset(seed=2)
        twin.reset(seed=2)
        with pytest.raises(E.AlreadyInFlight) as e:
            venv.send(np.zeros((2, 3)), [6, 1])
        assert e.value.env_ids == [6, 1]
        with pytest.raises(E.AlreadyInFlight):
            venv.step(np.zeros((n, 3)))
        o, _, _, _, info = venv.recv()
        first = info["env_id"]
        assert len(first) == 4
        good = np.full((4, 3), 0.2)
        for bad_ids, match in ([[0, 1, 2, 8]], "lie in"), ([[0, 0, 1, 2]], "repeat"), ([[0.5, 1, 2, 3]], "integers"), ([[]], "empty"):
            with pytest.raises(E.InvalidEnvIds, match=match):
                venv.send(good if len(bad_ids[0]) == 4 else np.zeros((0, 3)), bad_ids[0])
        with pytest.raises(E.InvalidAction, match=r"shape \(4, 3\)"):
            venv.send(np.zeros((3, 3)), first)
        bad = good.copy()
        bad[2, 1] = np.nan
        with pytest.raises(E.NonFiniteAction, match=f"sub-environment {first[2]}"):
            venv.send(bad, first)
        bad[2, 1] = 1.5
        with pytest.raises(E.ActionOutOfRange, match=f"sub-environment {first[2]}"):
            venv.send(bad, first)
        # None of that sent anything: these sub-environments are idle, the others ready.
        assert (venv._engine.state[first] == 0).all()
        o2, _, _, _, info2 = venv.recv()
        rest = info2["env_id"]
        assert sorted(first.tolist() + rest.tolist()) == list(range(n))
        with pytest.raises(E.NothingInFlight, match="0 are sent"):
            venv.recv()
        # One good step of everyone: the same as the twin's (nothing was applied twice,
        # nothing lost); then a reset with requests in flight reads them first.
        a = np.full((n, 3), 0.2)
        venv.send(a[first], first)
        venv.send(a[rest], rest)
        res = {}
        for _ in range(2):
            o, r, *_, info = venv.recv()
            res.update({int(i): o[k] for k, i in enumerate(info["env_id"])})
        tw, *_ = twin.step(a)
        assert all(np.array_equal(res[i], tw[i]) for i in range(n))
        assert [x["seq"] for x in venv.servers[0].list_sessions()] == [2] * n, "reset + one step each"
        venv.send(a[first], first)
        obs, _ = venv.reset(seed=3)
        assert np.array_equal(obs, twin.reset(seed=3)[0])
        assert venv._engine.n_in_flight == venv._engine.n_ready == 0
    finally:
        venv.close()
        twin.close()


def test_a_timed_out_async_batch_is_sent_again_and_applied_once(fresh_server):
    # The server is frozen while one group's batch is in flight, until its retry is sent:
    # the first try times out, the retry (the same ops, the same sequence numbers) is queued
    # behind it, and after the thaw the server applies the batch once and answers the retry
    # from its cache. Every trajectory stays the sync one's, and the server counts each step
    # once.
    from test_exactly_once import _stop
    import signal

    n, T = 4, 12
    kw = dict(endpoint=fresh_server.endpoint, server_id=fresh_server.server_id, scenario="gravel-0", mode="direct")
    venv = ExcavatorVectorEnv(n, batch_size=2, timeout=2.0, **kw)
    ref = ExcavatorVectorEnv(n, **kw)
    acts = np.random.default_rng(5).uniform(-0.5, 0.5, size=(T, n, 3))
    want = [ref.reset(seed=8)[0]] + [ref.step(acts[t])[0] for t in range(T)]
    venv.async_reset(seed=8)
    ids_a = venv.recv()[4]["env_id"]
    ids_b = venv.recv()[4]["env_id"]  # nothing in flight now
    server = venv.servers[0]
    plain, sent = server.send, []

    def send(payload, timeout=None, handler=None):
        sent.append(payload)
        out = plain(payload, timeout, handler)
        if len(sent) == 2:
            fresh_server.proc.send_signal(signal.SIGCONT)
            server.send = plain
        return out

    steps = np.zeros(n, dtype=int)
    got = {i: [want[0][i]] for i in range(n)}
    _stop(fresh_server.proc)
    server.send = send
    t0 = time.monotonic()
    venv.send(acts[0, ids_a], ids_a)
    steps[ids_a] += 1
    o, r, te, tr, info = venv.recv()  # waits through the timeout and the retry
    assert time.monotonic() - t0 >= 1.0, "the first try timed out"
    assert len(sent) == 2 and sent[0][:4] == sent[1][:4] and sent[0][12:] == sent[1][12:], "the retry is the same batch"
    assert info["env_id"].tolist() == ids_a.tolist() and not info.get("server_unavailable", np.zeros(1)).any()
    for k, i in enumerate(ids_a):
        got[i].append(o[k])
    venv.send(acts[0, ids_b], ids_b)
    steps[ids_b] += 1
    venv.send(acts[1, ids_a], ids_a)
    steps[ids_a] += 1
    while any(len(got[i]) <= T for i in range(n)):
        o, r, te, tr, info = venv.recv()
        ids = info["env_id"]
        for k, i in enumerate(ids):
            got[i].append(o[k])
        if (steps[ids] < T).all():
            venv.send(acts[steps[ids], ids], ids)
            steps[ids] += 1
    for i in range(n):
        assert all(np.array_equal(want[t][i], got[i][t]) for t in range(T + 1)), f"sub-environment {i}"
    ref.close()
    # The server agrees: each session (created by the first reset) applied T steps once.
    assert [(x["steps"], x["seq"]) for x in server.list_sessions()] == [(T, T)] * n
    venv.close()


def _async_in_child(endpoint, server_id, out):
    """In a forked child: 4 sub-environments in groups of 2 through the zenoh proxy."""
    from excavator_gym.transport.proxy import ProxySession

    venv = ExcavatorVectorEnv(4, batch_size=2, endpoint=endpoint, server_id=server_id, scenario="gravel-0")
    try:
        assert isinstance(venv._conn.session, ProxySession)
        venv.async_reset(seed=3)
        got = {i: [] for i in range(4)}
        for _ in range(10):
            o, _, _, _, info = venv.recv()
            for k, i in enumerate(info["env_id"]):
                got[int(i)].append(o[k])
            venv.send(np.full((2, 3), 0.1), info["env_id"])
        venv.recv()
        venv.recv()
        last = venv.step(np.full((4, 3), 0.1))[0]
        out.put(({i: np.stack(x) for i, x in got.items()}, last))
    except BaseException as e:
        out.put(repr(e))
    finally:
        venv.close()


def test_async_in_a_forked_child_goes_through_the_proxy(server):
    # zenoh runs in this process, so a forked child reaches it through the proxy helper,
    # whose answers come in the order the queries were sent: send/recv work there as here.
    import multiprocessing

    ref = ExcavatorVectorEnv(4, endpoint=server.endpoint, server_id=server.server_id, scenario="gravel-0")
    want = [ref.reset(seed=3)[0]] + [ref.step(np.full((4, 3), 0.1))[0] for _ in range(6)]
    ctx = multiprocessing.get_context("fork")
    out = ctx.Queue()
    p = ctx.Process(target=_async_in_child, args=(server.endpoint, server.server_id, out))
    p.start()
    try:
        res = out.get(timeout=60)
    finally:
        p.join(30)
        ref.close()
    assert not isinstance(res, str), res
    got, last = res
    # Each sub-environment was received 5 times (its reset and 4 steps), then sent once more.
    for i in range(4):
        assert len(got[i]) == 5 and all(np.array_equal(got[i][t], want[t][i]) for t in range(5)), i
    assert np.array_equal(last, want[6])


def test_async_reset_creates_again_a_session_the_server_lost(server):
    # A session closed behind the env's back (as a reclaimed one, or after a restart):
    # async_reset's reset of it is answered UnknownSession, and recv creates it again and
    # returns its first observation with the others', as reset does.
    kw = dict(endpoint=server.endpoint, server_id=server.server_id, scenario="gravel-p30")
    venv, twin = ExcavatorVectorEnv(4, batch_size=2, **kw), ExcavatorVectorEnv(4, **kw)
    try:
        venv.reset(seed=0)
        lost = venv._sessions[1]
        venv.servers[0].request({"Close": {"session": list(lost)}})
        venv.async_reset(seed=6)
        obs = {}
        for _ in range(2):
            o, r, te, tr, info = venv.recv()
            obs.update({int(i): o[k] for k, i in enumerate(info["env_id"])})
            assert not r.any() and not te.any() and not tr.any()
        want, _ = twin.reset(seed=6)
        assert all(np.array_equal(obs[i], want[i]) for i in range(4))
        assert venv._sessions[1] != lost and len(venv.servers[0].list_sessions()) == 4
        a = np.full((4, 3), 0.2, np.float32)
        venv.send(a[[0, 1]], [0, 1])
        venv.send(a[[2, 3]], [2, 3])
        got = {}
        for _ in range(2):
            o, *_, info = venv.recv()
            got.update({int(i): o[k] for k, i in enumerate(info["env_id"])})
        want = twin.step(a)[0]
        assert all(np.array_equal(got[i], want[i]) for i in range(4))
    finally:
        venv.close()
        twin.close()
