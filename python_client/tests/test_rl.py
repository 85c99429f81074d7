"""What an RL user relies on: bounded reward with its terms, observation scales, the
residual's authority, time limits, seeds, fork safety and the importable id."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import excavator_gym
from excavator_gym import ExcavatorEnv, ExcavatorVectorEnv, ServerUnavailable
from excavator_gym.env import REWARD_TERMS
from excavator_gym.spaces import LAST_ACTION_NAMES
from excavator_gym.transport.observation_layout import OBSERVATION

from conftest import free_port

OBS_DIM = len(OBSERVATION)


def make(server, **kw):
    return gym.make(excavator_gym.ENV_ID, endpoint=server.endpoint, server_id=server.server_id, **kw)


def test_reward_is_in_0_1_and_is_one_minus_its_terms(server):
    env = make(server, scenario="gravel-0")
    env.reset(seed=0)
    env.action_space.seed(0)
    rewards, terms = [], []
    for _ in range(300):
        _, r, te, tr, info = env.step(env.action_space.sample())
        rewards.append(r)
        terms.append(info["reward_terms"])
        assert not te
    env.close()
    rewards, terms = np.array(rewards), np.array(terms)
    assert terms.shape == (300, len(REWARD_TERMS))
    assert np.all((rewards >= 0.0) & (rewards <= 1.0))
    # The tracking reward's weights (vertical 0.9, joint 0.05, command rate 0.05).
    assert np.all(terms >= 0.0) and np.all(terms <= [0.9, 0.05, 0.05])
    assert np.allclose(rewards, 1.0 - terms.sum(axis=1), rtol=0, atol=1e-12)


def test_observations_of_a_baseline_episode_lie_within_10(server):
    """The documented physical scales (cm, 10 MPa, ...): every element of every
    observation of a baseline episode scraping gravel lies within +/-10 without any
    normalisation."""
    env = make(server, scenario="gravel-p30")
    obs, _ = env.reset(seed=0)
    seen = [obs]
    done = False
    while not done:
        obs, _, te, tr, _ = env.step(np.zeros(3, np.float32))
        seen.append(obs)
        done = te or tr
    env.close()
    worst = np.abs(np.array(seen)).max(axis=0)
    names = [f.name for f in env.unwrapped.spec_reply.observation]
    assert worst.max() < 10.0, dict(zip(names, worst.round(2)))
    # ... and they are not all squashed to nothing: pressures, errors and angles matter.
    pressures = [i for i, n in enumerate(names) if n.startswith("p_")]
    angles = [names.index(n) for n in ("q_boom", "q_arm", "q_bucket")]
    assert worst[pressures].max() > 1.0 and worst[angles].max() > 1.0


def test_the_spec_states_what_a_residual_of_one_means(server):
    env = make(server)
    res = env.unwrapped.spec_reply.residual
    assert [f.name for f in res] == ["tip_normal_offset", "tip_tangent_offset", "attack_offset"]
    assert [f.high for f in res] == pytest.approx([0.02, 0.02, np.radians(0.5)])
    assert all(f.low == -f.high for f in res)
    env.close()


def test_registered_time_limit_and_make_vec_max_episode_steps(server):
    env = make(server)
    assert env.spec.max_episode_steps == excavator_gym.MAX_EPISODE_STEPS == 900
    env.close()
    venv = gym.make_vec(excavator_gym.ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", endpoint=server.endpoint, server_id=server.server_id, max_episode_steps=50)
    venv.reset(seed=0)
    for k in range(1, 53):
        _, rew, te, tr, _ = venv.step(np.zeros((2, 3), np.float32))
        if k == 50:
            assert tr.all() and not te.any()
        elif k == 51:
            assert (rew == 0).all() and not tr.any()  # the autoreset step (NEXT_STEP)
        else:
            assert not tr.any()
    venv.close()


def test_same_step_autoreset_returns_the_new_episode_and_the_final_obs(server):
    kw = dict(endpoint=server.endpoint, server_id=server.server_id, scenario="free-0", max_episode_steps=20)
    same = ExcavatorVectorEnv(2, autoreset_mode=AutoresetMode.SAME_STEP, **kw)
    nxt = ExcavatorVectorEnv(2, **kw)
    assert same.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    so, _ = same.reset(seed=0)
    no, _ = nxt.reset(seed=0)
    first = so.copy()
    for k in range(1, 21):
        so, sr, ste, str_, sinfo = same.step(np.zeros((2, 3), np.float32))
        no, nr, nte, ntr, _ = nxt.step(np.zeros((2, 3), np.float32))
        assert np.array_equal(sr, nr) and np.array_equal(str_, ntr)
    assert str_.all() and sinfo["_final_obs"].all()
    assert np.array_equal(np.stack(sinfo["final_obs"]), no)  # the last observation
    assert np.array_equal(so, first)  # the next episode's first (presets: seeds do not matter)
    no, *_ = nxt.step(np.zeros((2, 3), np.float32))
    assert np.array_equal(no, first)
    same.close()
    nxt.close()


def test_server_unavailable_names_the_endpoint():
    ep = f"tcp/127.0.0.1:{free_port()}"
    with pytest.raises(ServerUnavailable, match=ep.replace(".", r"\.")):
        ExcavatorEnv(endpoint=ep, timeout=0.5)


def test_seeds_draw_the_randomised_parameters(server):
    """What a seed changes: with randomisation, the parameters (here the payload) and so
    the episode; a preset without randomisation or noise is the same for every seed."""
    rand = {"preset": "free-0", "randomization": {"payload_kg": [0.0, 1000.0]}}
    a, b = make(server, scenario=rand), make(server, scenario="free-0")
    runs = {}
    for env, name in ((a, "rand"), (b, "preset")):
        for seed in (1, 2):
            env.reset(seed=seed)
            for _ in range(200):
                obs, *_ = env.step(np.zeros(3, np.float32))
            runs[name, seed] = obs
    assert not np.array_equal(runs["rand", 1], runs["rand", 2])
    assert np.array_equal(runs["preset", 1], runs["preset", 2])
    a.close()
    b.close()


def _run(code: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=timeout, env=env)


def test_async_make_vec_with_default_arguments_works_after_the_parent_used_zenoh(server):
    """``gym.make_vec(..., vectorization_mode="async")`` with the default (fork) context,
    in a process that holds a live zenoh session when the workers are forked."""
    out = _run(f"""
        import gymnasium as gym, numpy as np, excavator_gym
        kw = dict(endpoint="{server.endpoint}", server_id="{server.server_id}")
        parent = gym.make(excavator_gym.ENV_ID, **kw)   # a live session in the parent
        parent.reset(seed=0); parent.step(np.zeros(3, np.float32))
        venv = gym.make_vec(excavator_gym.ENV_ID, num_envs=2, vectorization_mode="async", **kw)
        obs, _ = venv.reset(seed=0)
        for _ in range(20):
            obs, r, te, tr, info = venv.step(np.zeros((2, 3), np.float32))
        parent.step(np.zeros(3, np.float32))
        venv.close()
        parent.close()
        print("ok", obs.shape)
    """)
    assert out.returncode == 0 and f"ok {(2, OBS_DIM)}" in out.stdout, out.stderr[-3000:]


def test_a_fresh_process_makes_the_env_from_the_importable_id(server):
    out = _run(f"""
        import sys, gymnasium as gym, numpy as np
        assert "excavator_gym" not in sys.modules
        env = gym.make("{excavator_gym.IMPORTABLE_ENV_ID}", endpoint="{server.endpoint}", server_id="{server.server_id}")
        env.reset(seed=0)
        obs, *_ = env.step(np.zeros(3, np.float32))
        env.close()
        print("ok", obs.shape, env.spec.max_episode_steps)
    """)
    assert out.returncode == 0 and f"ok {(OBS_DIM,)} 900" in out.stdout, out.stderr[-3000:]


def test_the_v0_reward_is_selectable_by_name_and_keeps_its_weights(server):
    """``reward={"kind": "v0"}`` is the first reward (0.8 at 2 cm, 0.1, 0.1); on the same
    episode the tracking reward's vertical cost is larger (its 5 mm scale)."""
    costs = {}
    for kind in ("v0", "tracking"):
        env = make(server, scenario={"preset": "free-0", "reward": {"kind": kind}})
        env.reset(seed=0)
        terms = []
        for _ in range(200):
            _, r, _, _, info = env.step(np.zeros(3, np.float32))
            terms.append(info["reward_terms"])
            assert r == pytest.approx(1.0 - info["reward_terms"].sum(), abs=1e-12)
        env.close()
        costs[kind] = np.array(terms)
    assert np.all(costs["v0"] <= [0.8, 0.1, 0.1])
    assert costs["tracking"][:, 0].sum() > 2 * costs["v0"][:, 0].sum()


def test_normalized_observations_and_the_last_action(server):
    """``normalize=True`` scales by the documented table (the space's bounds too) and a
    baseline episode then lies within +/-5; ``last_action=True`` appends the previous
    action (zero after a reset); every element is named, in the reset's info too."""
    env = make(server, scenario="gravel-p30", normalize=True, last_action=True)
    raw = make(server, scenario="gravel-p30")
    obs, info = env.reset(seed=0)
    robs, _ = raw.reset(seed=0)
    u = env.unwrapped
    # The server's observation, then the client's last action (as ``ObservationMap`` adds it).
    dim = OBS_DIM + len(LAST_ACTION_NAMES["residual"])
    assert obs.shape == (dim,) and env.observation_space.shape == (dim,)
    assert info["observation_names"] == u.observation_names and u.observation_names[-3:] == ("a_prev_normal", "a_prev_tangent", "a_prev_attack")
    assert len(u.observation_layout) == dim and info["reward_term_names"] == REWARD_TERMS
    assert np.all(obs[OBS_DIM:] == 0.0)
    m = u._obs_map
    assert np.allclose(obs[:OBS_DIM], (robs - m.centre[:OBS_DIM]) / m.scale[:OBS_DIM], atol=1e-5)
    seen = [obs]
    rng = np.random.default_rng(0)
    for k in range(300):
        a = (0.3 * rng.standard_normal(3)).clip(-1, 1).astype(np.float32) if k % 2 else np.zeros(3, np.float32)
        obs, _, te, tr, _ = env.step(a)
        raw.step(a)
        assert np.allclose(obs[OBS_DIM:], a) and env.observation_space.contains(obs)
        seen.append(obs)
    env.close()
    raw.close()
    worst = np.abs(np.array(seen)[:, :OBS_DIM]).max(axis=0)
    assert worst.max() < 5.0, dict(zip(u.observation_names, worst.round(2)))
    assert worst.max() > 0.5  # not squashed to zero, as normalising by the bounds does


def test_the_vector_env_renders_one_frame_per_sub_environment(server):
    venv = ExcavatorVectorEnv(3, endpoint=server.endpoint, server_id=server.server_id, render_mode="rgb_array",
                              scenario=["free-0", "gravel-0", "free-p30"])
    venv.reset(seed=0)
    first = venv.render()
    for _ in range(150):  # 1.5 s: the tip has moved some 40 cm along the line
        venv.step(np.zeros((3, 3), np.float32))
    frames = venv.render()
    venv.close()
    assert len(frames) == 3 and all(f.shape == (400, 640, 3) and f.dtype == np.uint8 for f in frames)
    assert not np.array_equal(frames[0], frames[1])  # soil under the gravel line only
    assert any(not np.array_equal(a, b) for a, b in zip(first, frames))  # the trace grew


def test_train_sb3_hyperparams_override_the_recipe_without_touching_it():
    from excavator_gym.rl.train_sb3 import RECIPES, parse_args, with_hyperparams

    model = RECIPES["sac"]["model"]
    before = repr(model)
    out = with_hyperparams(model, ["gradient_steps=7", "ent_coef=auto_0.01", "policy_kwargs.net_arch=[64, 64]"])
    assert out["gradient_steps"] == 7 and out["ent_coef"] == "auto_0.01"
    assert out["policy_kwargs"]["net_arch"] == [64, 64]
    # The recipe itself is unchanged, and the other settings are kept.
    assert repr(model) == before
    assert out["batch_size"] == model["batch_size"] and out["learning_rate"] == model["learning_rate"]
    with pytest.raises(SystemExit):
        with_hyperparams(model, ["gradient_steps"])
    # The kept model is chosen on the validation scenarios unless asked otherwise.
    assert parse_args([]).eval_scenarios == "validation"
