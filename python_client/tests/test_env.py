"""ExcavatorEnv against a real server process."""

from __future__ import annotations

import json
import subprocess
import time
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import excavator_gym
from excavator_gym import ExcavatorEnv, ServerUnavailable
from excavator_gym import errors as E
from excavator_gym.transport.client import Connection
from excavator_gym.transport.observation_layout import OBSERVATION

from conftest import ServerProcess, excavator_bin, free_port, reset_until_reconnected

OBS_DIM = len(OBSERVATION)


def make(server, **kw):
    kw.setdefault("timeout", 5.0)
    return gym.make(excavator_gym.ENV_ID, endpoint=server.endpoint, server_id=server.server_id, **kw)


def rollout(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    rewards = []
    for a in actions:
        obs, r, term, trunc, _ = env.step(a)
        out.append(obs)
        rewards.append(r)
        if term or trunc:
            break
    return np.array(out), np.array(rewards)


@pytest.mark.parametrize("mode", ["residual", "direct"])
def test_check_env_passes_without_warnings(server, mode):
    env = make(server, mode=mode, scenario="gravel-p30", render_mode="rgb_array")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []
    env.close()


def test_spaces_come_from_the_servers_spec(server):
    env = make(server)
    u = env.unwrapped
    spec = u.server.spec
    assert u.observation_space.shape == (len(spec.observation),) == (OBS_DIM,)
    assert u.observation_space.dtype == np.float32
    assert np.array_equal(u.observation_space.low, np.float32([f.low for f in spec.observation]))
    assert u.action_space == gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
    assert spec.dt == pytest.approx(0.01)
    obs, _ = env.reset(seed=1)
    env.action_space.seed(1)
    for _ in range(300):
        # Random full-scale residuals: episodes end early, and observations stay in bounds.
        obs, _, term, trunc, _ = env.step(env.action_space.sample())
        assert obs.dtype == np.float32 and u.observation_space.contains(obs)
        if term or trunc:
            obs, _ = env.reset()
    env.close()


def test_same_seed_same_episode_and_noise_depends_on_the_seed(server):
    scenario = {"preset": "free-0", "angle_noise_rad": 1e-4, "pressure_noise_pa": 2e4}
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.3, 0.3, size=(200, 3)).astype(np.float32)
    a, b = make(server, scenario=scenario), make(server, scenario=scenario)
    oa, ra = rollout(a, 42, actions)
    ob, rb = rollout(b, 42, actions)
    assert np.array_equal(oa, ob) and np.array_equal(ra, rb)
    oc, _ = rollout(b, 43, actions)
    assert not np.array_equal(oa, oc)
    # A seeded first reset makes the later unseeded resets reproducible too.
    a.reset(seed=7)
    b.reset(seed=7)
    assert np.array_equal(a.reset()[0], b.reset()[0])
    a.close()
    b.close()


def test_zero_residual_is_exactly_the_tdcsa_iss_baseline_of_excavator_eval(server):
    env = make(server, mode="residual", scenario="gravel-0")
    env.reset(seed=0)
    err, cmd = [], []
    while True:
        _, _, term, trunc, info = env.step(np.zeros(3, np.float32))
        err.append(info["vertical_error_m"])
        cmd.append(info["command"])
        if term or trunc:
            break
    env.close()
    out = subprocess.run([str(excavator_bin()), "eval", "--controller", "tdcsa-iss", "--incline", "0", "--contact", "gravel", "--json"], capture_output=True, text=True, check=True)
    (ref,) = json.loads(out.stdout)
    e = np.array(err) * 100.0
    assert len(e) == ref["steps"] == 900
    assert np.abs(e).max() == ref["max_abs_vertical_error_cm"]
    assert np.sqrt(np.mean(e**2)) == pytest.approx(ref["rms_vertical_error_cm"], rel=1e-12)
    assert e.mean() == pytest.approx(ref["mean_vertical_error_cm"], rel=1e-12)
    assert np.mean(np.array(cmd) ** 2, axis=0) == pytest.approx(ref["effort"], rel=1e-12)
    # The baseline is within the paper's 4 cm band; the residual changes the command.
    assert ref["max_abs_vertical_error_cm"] < 4.0


@pytest.mark.parametrize("ext", [".json", ".toml"])
def test_one_scenario_file_is_one_scenario_for_eval_and_the_client(server, tmp_path, ext):
    """A scenario file with a preset and overrides, read by ``scenarios.read_file`` and sent
    as it is, is the scenario ``excavator eval --scenario FILE`` runs: TDCSA-ISS (the zero
    residual) gives the same metrics to the last bit."""
    from excavator_gym import scenarios as sc

    if ext == ".toml":
        pytest.importorskip("tomllib")
        text = 'preset = "gravel-p30"\nname = "g-file"\npayload_kg = 300.0\n[line]\nlength_m = 3.5\n'
    else:
        text = json.dumps({"preset": "gravel-p30", "name": "g-file", "payload_kg": 300.0, "line": {"length_m": 3.5}})
    path = tmp_path / f"scenario{ext}"
    path.write_text(text)
    env = make(server, mode="residual", scenario=sc.read_file(path))
    _, info = env.reset(seed=0)
    assert info["task"]["scenario"] == "g-file" and info["task"]["contact"]
    err = []
    while True:
        _, _, term, trunc, info = env.step(np.zeros(3, np.float32))
        err.append(info["vertical_error_m"])
        if term or trunc:
            break
    env.close()
    out = subprocess.run([str(excavator_bin()), "eval", "--controller", "tdcsa-iss", "--scenario", str(path), "--json"], capture_output=True, text=True, check=True)
    (ref,) = json.loads(out.stdout)
    e = np.array(err) * 100.0
    assert ref["scenario"] == "g-file" and len(e) == ref["steps"]
    assert np.abs(e).max() == ref["max_abs_vertical_error_cm"]
    assert np.sqrt(np.mean(e**2)) == pytest.approx(ref["rms_vertical_error_cm"], rel=1e-12)


def test_a_residual_shifts_the_tracked_reference(server):
    """Holding the normal offset at +1 (3 cm, the spec's stated authority) raises the tip
    by about that much over the motion's middle; the zero residual is the baseline."""
    env = make(server, mode="residual")
    zero = make(server, mode="residual")
    env.reset(seed=3)
    zero.reset(seed=3)
    high = env.unwrapped.spec_reply.residual[0].high
    shift, changed = [], False
    for k in range(600):
        _, _, _, _, i1 = env.step(np.float32([1.0, 0.0, 0.0]))
        _, _, _, _, i0 = zero.step(np.zeros(3, np.float32))
        changed |= not np.array_equal(i1["command"], i0["command"])
        if k >= 300:
            shift.append(i1["vertical_error_m"] - i0["vertical_error_m"])
    assert changed
    assert np.mean(shift) == pytest.approx(high, abs=0.01)
    env.close()
    zero.close()


def test_bad_actions_raise_typed_errors_and_change_nothing(server):
    env, twin = make(server, mode="direct"), make(server, mode="direct")
    env.reset(seed=5)
    twin.reset(seed=5)
    for bad, exc, text in [
        (np.zeros(2), E.InvalidAction, "shape"),
        (np.zeros((1, 3)), E.InvalidAction, "shape"),
        ("abc", E.InvalidAction, "action"),
        (np.float32([0.1, np.nan, 0.0]), E.NonFiniteAction, "finite"),
        (np.float32([0.1, 0.0, np.inf]), E.NonFiniteAction, "finite"),
        (np.float32([1.5, 0.0, 0.0]), E.ActionOutOfRange, "1.5"),
    ]:
        with pytest.raises(exc, match=text):
            env.step(bad)
    a = np.float32([0.4, -0.2, 0.1])
    assert np.array_equal(env.step(a)[0], twin.step(a)[0])
    env.close()
    twin.close()


def test_invalid_scenarios_raise_with_the_servers_message(server):
    env = make(server)
    with pytest.raises(E.InvalidScenario, match="unknown scenario preset `nope`"):
        env.reset(options={"scenario": "nope"})
    with pytest.raises(E.InvalidScenario, match="incline_deg"):
        env.reset(options={"scenario": {"line": {"incline_deg": 80.0}}})
    env.close()


def test_the_specs_default_scenario_is_the_default_and_a_keyed_field_edits_it(server):
    """``Spec.default_scenario_json`` sent back unchanged is the default
    scenario (the episode of no scenario, bit for bit); one field written by its keyed
    path (``plant.hydraulics.valves.boom.overlap``) changes the episode; the valves as an
    array (the form before protocol version 6) are refused naming the field."""
    plain = make(server, mode="direct")
    spec = plain.unwrapped.server.spec
    published = make(server, mode="direct", scenario=spec.default_scenario_json)
    actions = np.random.default_rng(3).uniform(-1.0, 1.0, size=(150, 3)).astype(np.float32)
    oa, ra = rollout(plain, 5, actions)
    ob, rb = rollout(published, 5, actions)
    assert np.array_equal(oa, ob) and np.array_equal(ra, rb)
    doc = spec.default_scenario()
    boom = doc["plant"]["hydraulics"]["valves"]["boom"]
    edited = make(server, mode="direct", scenario={"plant": {"hydraulics": {"valves": {"boom": {"overlap": boom["overlap"] - 0.1}}}}})
    oc, _ = rollout(edited, 5, actions)
    assert oc.shape == oa.shape and not np.array_equal(oa, oc)
    array = [doc["plant"]["hydraulics"]["valves"][k] for k in ("boom", "arm", "bucket")]
    with pytest.raises(E.InvalidScenario, match=r"at `plant\.hydraulics\.valves`: .*keyed by link"):
        plain.reset(options={"scenario": {"plant": {"hydraulics": {"valves": array}}}})
    for env in (plain, published, edited):
        env.close()


def test_reset_options_override_scenario_fields(server):
    env = make(server, scenario="free-0")
    _, info = env.reset(seed=0, options={"line": {"incline_deg": 10.0}})
    t = info["task"]
    # Incline: the surface's rise with x (away from the machine); the tip moves towards it.
    slope = np.degrees(np.arctan2(t["line_start_m"][1] - t["line_end_m"][1], t["line_start_m"][0] - t["line_end_m"][0]))
    assert slope == pytest.approx(10.0, abs=1e-9) and not t["contact"]
    _, info = env.reset(options={"scenario": "gravel-p30"})
    assert info["task"]["contact"] and info["task"]["scenario"] == "gravel-p30"
    env.close()


def test_reset_options_are_layered_over_a_scenario_dict_by_the_server(server):
    """Options over a scenario that is itself fields over a preset: the client nests them
    (``{"preset": <scenario>, **options}``) and the server merges, field by field, giving
    the episode of the scenario written out whole."""
    from excavator_gym import scenarios as sc

    base = {"preset": "gravel-0", "name": "g10", "line": {"incline_deg": 10.0}}
    layered = make(server, mode="direct", scenario=base)
    whole = make(server, mode="direct", scenario={"preset": "gravel-0", "name": "g10", "payload_kg": 300.0, "line": {"incline_deg": 10.0, "length_m": 3.0}})
    _, a = layered.reset(seed=0, options={"payload_kg": 300.0, "line": {"length_m": 3.0}})
    _, b = whole.reset(seed=0)
    assert a["task"] == b["task"] and a["task"]["scenario"] == "g10" and a["task"]["contact"]
    length = np.hypot(*np.subtract(a["task"]["line_end_m"], a["task"]["line_start_m"]))
    assert length == pytest.approx(3.0, abs=1e-9)
    act = np.float32([0.3, -0.2, 0.1])
    for _ in range(50):
        oa, ra, *_ = layered.step(act)
        ob, rb, *_ = whole.step(act)
        assert np.array_equal(oa, ob) and ra == rb
    # What was sent: the scenario nested as the preset, the options beside it.
    assert sc.with_overrides(base, {"payload_kg": 1.0}) == {"preset": base, "payload_kg": 1.0}
    layered.close()
    whole.close()


def test_render_draws_the_arm_the_line_and_the_soil(server):
    env = make(server, scenario="gravel-0", render_mode="rgb_array")
    env.reset(seed=0)
    f0 = env.render()
    assert f0.shape == (400, 640, 3) and f0.dtype == np.uint8
    colors = {tuple(c) for c in f0.reshape(-1, 3)}
    assert (176, 141, 96) in colors and (230, 160, 30) in colors and (40, 90, 200) in colors
    for _ in range(200):
        env.step(np.zeros(3, np.float32))
    assert (env.render() != f0).any()
    env.close()
    free = make(server, scenario="free-0", render_mode="rgb_array")
    free.reset(seed=0)
    assert (176, 141, 96) not in {tuple(c) for c in free.render().reshape(-1, 3)}
    free.close()


def test_close_is_idempotent_and_closes_the_server_session(server):
    env = make(server)
    env.reset(seed=0)
    # ListSessions shows a client its own sessions (protocol 3): the env's one, by its id.
    inner = env.unwrapped
    assert [bytes(x["session"]) for x in inner.server.list_sessions()] == [inner._session]
    sid = inner._session
    env.close()
    env.close()
    # Closed on the server: another client naming it gets UnknownSession.
    conn = Connection(server.endpoint)
    s = conn.server(server.server_id)
    with pytest.raises(E.UnknownSession):
        s.request({"Close": {"session": list(sid)}})
    assert s.list_sessions() == [], "another client sees none of the env's sessions"
    conn.close()


def test_discovers_the_server_through_liveliness(server):
    env = ExcavatorEnv(endpoint=server.endpoint)
    assert env.server.server_id == server.server_id
    env.close()


def test_server_full_is_a_typed_error():
    s = ServerProcess(extra=["--max-sessions", "1"]).start()
    try:
        a = ExcavatorEnv(endpoint=s.endpoint, server_id=s.server_id)
        a.reset(seed=0)
        b = ExcavatorEnv(endpoint=s.endpoint, server_id=s.server_id)
        with pytest.raises(E.ServerFull, match="server full"):
            b.reset(seed=0)
        a.close()
        b.reset(seed=0)  # room again
        b.close()
    finally:
        s.stop()


def test_no_server_raises_within_the_timeout():
    t = time.monotonic()
    with pytest.raises(ServerUnavailable, match="within 1 s"):
        ExcavatorEnv(endpoint=f"tcp/127.0.0.1:{free_port()}", timeout=1.0)
    assert time.monotonic() - t < 5.0


def test_unknown_server_id_raises_within_the_timeout(server):
    t = time.monotonic()
    with pytest.raises(ServerUnavailable, match="no-such-server"):
        ExcavatorEnv(endpoint=server.endpoint, server_id="no-such-server", timeout=1.0)
    assert time.monotonic() - t < 5.0


def test_server_restart_raises_clearly_then_a_reset_recovers(fresh_server):
    env = ExcavatorEnv(endpoint=fresh_server.endpoint, server_id=fresh_server.server_id, timeout=1.0, mode="direct")
    env.reset(seed=0)
    env.step(np.zeros(3, np.float32))
    fresh_server.kill()
    t = time.monotonic()
    with pytest.raises(ServerUnavailable, match="no reply"):
        env.step(np.zeros(3, np.float32))
    assert time.monotonic() - t < 3.0
    restarted = ServerProcess(port=fresh_server.port, server_id=fresh_server.server_id).start()
    try:
        # Until the client has reconnected the server is unavailable; afterwards the old
        # session is unknown to the new process. Both are clear errors.
        with pytest.raises((ServerUnavailable, E.UnknownSession)):
            env.step(np.zeros(3, np.float32))
        obs, _ = reset_until_reconnected(env, seed=0)
        twin = ExcavatorEnv(endpoint=restarted.endpoint, server_id=restarted.server_id, mode="direct")
        assert np.array_equal(obs, twin.reset(seed=0)[0])
        a = np.float32([0.3, 0.2, -0.1])
        assert np.array_equal(env.step(a)[0], twin.step(a)[0])
        twin.close()
        env.close()
    finally:
        restarted.stop()


def test_step_info_carries_the_grounds_figures_and_the_surface_ahead(server):
    # A 10 cm cut with the optional surface observation: each step's info carries the soil's
    # forces and volumes and the base's pitch (as `excavator eval --json` sums them), and the
    # ground's height ahead of the tip inside the spec's bounds; free space has zeros.
    from excavator_gym.transport.fast import SOIL_FIELDS

    env = make(server, scenario={"preset": "cut-gravel-10", "observation": {"surface_ahead": True}})
    spec = env.unwrapped.server.spec
    assert [f.name for f in spec.surface_ahead][:2] == ["surface_ahead_5cm", "surface_ahead_10cm"]
    env.reset(seed=0)
    infos = [env.step(np.zeros(3, dtype=np.float32))[4] for _ in range(100)]
    last = infos[-1]
    assert last["soil_cut_m3"] > 0.01 and last["soil_tangential_force_n"] > 1e3 and last["soil_penetration_m"] > 0.05
    assert abs(last["soil_cut_m3"] - (last["soil_carried_m3"] + last["soil_pile_m3"] + last["soil_spilt_m3"])) < 0.01 * last["soil_cut_m3"]
    for info in infos:
        s = info["surface_ahead"]
        assert s.shape == (len(spec.surface_ahead),)
        assert all(f.low <= v <= f.high for f, v in zip(spec.surface_ahead, s))
    env.close()
    free = make(server)
    free.reset(seed=0)
    info = free.step(np.zeros(3, dtype=np.float32))[4]
    assert all(info[f] == 0.0 for f in SOIL_FIELDS if f != "base_pitch_deg") and "surface_ahead" not in info
    free.close()


def test_a_connection_is_its_own_client_and_cannot_use_anothers_sessions(server):
    """Each connection identifies itself by a secret of its own (WIRE.md, "Clients"): a
    second connection that knows the first's session id lists none of its sessions and
    gets ``UnknownSession`` for a step of it; the first steps on."""
    env = ExcavatorEnv(endpoint=server.endpoint, server_id=server.server_id)
    other = Connection(server.endpoint)
    try:
        env.reset(seed=0)
        assert env.server.conn.attachment.startswith("secret:") and len(env.server.conn.attachment) == 7 + 64
        assert env.server.conn.attachment != other.attachment
        mine = env.server.list_sessions()
        assert [bytes(s["session"]) for s in mine] == [env._session]
        theirs = other.server(server.server_id)
        assert theirs.list_sessions() == []
        with pytest.raises(E.UnknownSession):
            theirs.request({"Step": {"session": list(env._session), "seq": int(env._engine.seq[0]), "action": [0.0] * 3}})
        env.step(np.zeros(3, dtype=np.float32))
    finally:
        other.close()
        env.close()
