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

from conftest import ServerProcess, reset_until_reconnected


def test_make_vec_returns_the_batched_env(server):
    env = gym.make_vec(excavator_gym.ENV_ID, num_envs=4, vectorization_mode="vector_entry_point", endpoint=server.endpoint, mode="residual")
    u = env.unwrapped if hasattr(env, "unwrapped") else env
    assert isinstance(u, ExcavatorVectorEnv)
    assert u.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert env.observation_space.shape == (4, 39) and env.observation_space.dtype == np.float32
    assert env.action_space.shape == (4, 3)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (4, 39) and obs.dtype == np.float32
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
    assert obs.shape == (n, 39)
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
        assert obs.shape == (12, 39)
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
