"""ExcavatorSB3VecEnv against SB3's VecEnv contract (opt-in: `make test-sb3`, which
installs stable-baselines3 and torch; skipped where stable-baselines3 is missing)."""

from __future__ import annotations

import time

import numpy as np
import pytest

sb3 = pytest.importorskip("stable_baselines3")

from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor  # noqa: E402

from excavator_gym import ExcavatorEnv, ExcavatorVectorEnv  # noqa: E402
from excavator_gym.sb3 import ExcavatorSB3VecEnv  # noqa: E402
from excavator_gym.transport.observation_layout import OBSERVATION  # noqa: E402

OBS_DIM = len(OBSERVATION)


def kw(server, **more):
    return dict(endpoint=server.endpoint, server_id=server.server_id, **more)


def test_it_steps_like_dummy_vec_env_over_single_envs_across_episode_ends(server):
    """Same observations, rewards, dones and infos (terminal_observation,
    TimeLimit.truncated) as SB3's DummyVecEnv over gymnasium envs, through a time limit,
    a termination and the resets after them."""
    from gymnasium.wrappers import TimeLimit

    tight = {"preset": "free-0", "limits": {"max_tracking_error_m": 0.02}}
    scen = ["free-0", tight]
    ours = ExcavatorSB3VecEnv(2, **kw(server, scenario=scen, max_episode_steps=60))
    ref = DummyVecEnv([lambda s=s: TimeLimit(ExcavatorEnv(**kw(server, scenario=s)), 60) for s in scen])
    ours.seed(5)
    ref.seed(5)
    oa, ob = ours.reset(), ref.reset()
    assert np.array_equal(oa, ob)
    rng = np.random.default_rng(0)
    ends = 0
    for k in range(130):
        a = rng.uniform(-1, 1, size=(2, 3)).astype(np.float32)
        if k < 40:
            a[1] = [-1.0, 1.0, 1.0]  # drives env 1 off its 2 cm limit: a termination
        oa, ra, da, ia = ours.step(a)
        ob, rb, db, ib = ref.step(a)
        assert np.array_equal(oa, ob), k
        assert np.allclose(ra, rb, rtol=0, atol=1e-6) and np.array_equal(da, db), k
        for x, y in zip(ia, ib):
            assert x["TimeLimit.truncated"] == y["TimeLimit.truncated"], k
            assert ("terminal_observation" in x) == ("terminal_observation" in y), k
            if "terminal_observation" in x:
                assert np.array_equal(x["terminal_observation"], y["terminal_observation"])
                ends += 1
    assert ends >= 3  # at least one termination and two time limits were crossed
    assert ours.get_attr("scenario") == scen and ours.get_attr("render_mode") == [None, None]
    ours.set_attr("scenario", "gravel-0", indices=[1])
    assert ours.env_method("get_wrapper_attr", "scenario") == ["free-0", "gravel-0"]
    assert ours.env_is_wrapped(DummyVecEnv) == [False, False]
    assert ours.seed(3) == [3, 4]
    ours.close()
    ref.close()


def test_ppo_learns_through_it_with_vec_monitor(server):
    from stable_baselines3 import PPO

    env = VecMonitor(ExcavatorSB3VecEnv(4, **kw(server, max_episode_steps=100)))
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=128, n_epochs=1, device="cpu", seed=0)
    model.learn(600)
    assert model.num_timesteps >= 600 and len(model.ep_info_buffer) >= 4
    env.close()


@pytest.mark.parametrize("start_method", [None, "fork"])
def test_subproc_vec_env_with_the_default_and_the_fork_start_method(server, start_method):
    """SB3's default start method (forkserver) and fork, in a process that holds a live
    zenoh session when the workers start."""
    endpoint, server_id = server.endpoint, server.server_id  # plain strings: picklable env fns
    parent = ExcavatorEnv(endpoint=endpoint, server_id=server_id)
    parent.reset(seed=0)
    env = SubprocVecEnv([lambda: ExcavatorEnv(endpoint=endpoint, server_id=server_id) for _ in range(2)], start_method=start_method)
    obs = env.reset()
    for _ in range(10):
        obs, r, d, i = env.step(np.zeros((2, 3), np.float32))
    assert obs.shape == (2, OBS_DIM)
    env.close()
    parent.step(np.zeros(3, np.float32))
    parent.close()


def test_one_batched_request_per_step_with_the_vector_envs_results_at_64(server):
    """The adapter's claim: one Batch request per step for all 64 sub-environments (none
    on steps without episode ends beyond it), and the vector env's results unchanged. Its
    throughput against ExcavatorVectorEnv's, same server and run, is printed (a bench
    figure, not asserted)."""
    rng = np.random.default_rng(0)
    acts = rng.uniform(-0.5, 0.5, size=(40, 64, 3)).astype(np.float32)
    v = ExcavatorVectorEnv(64, **kw(server))
    s = ExcavatorSB3VecEnv(64, **kw(server))
    v.reset(seed=0)
    s.seed(0)
    s.reset()
    sent = []
    server_handle = s.venv.servers[0]
    plain_send = server_handle.send
    server_handle.send = lambda payload, timeout=None: (sent.append(payload), plain_send(payload, timeout))[1]
    t = {"v": 0.0, "s": 0.0}
    for a in acts:
        t0 = time.perf_counter()
        ov, rv, *_ = v.step(a)
        t1 = time.perf_counter()
        os_, rs, ds, _ = s.step(a)
        t["v"] += t1 - t0
        t["s"] += time.perf_counter() - t1
        assert np.array_equal(os_, ov) and np.array_equal(rs, rv.astype(np.float32)) and not ds.any()
    assert len(sent) == len(acts), f"{len(sent)} requests for {len(acts)} steps"
    v.close()
    s.close()
    rate_v, rate_s = 64 * len(acts) / t["v"], 64 * len(acts) / t["s"]
    print(f"\nN=64: ExcavatorVectorEnv {rate_v:,.0f} env steps/s, ExcavatorSB3VecEnv {rate_s:,.0f} ({100 * rate_s / rate_v:.0f} %)")


def test_train_sb3_logs_tensorboard_checkpoints_and_resumes(server, tmp_path):
    """`train_sb3 --tensorboard --progress --checkpoint-every` writes event files, a
    progress bar and checkpoints; `--resume` continues from one with its step count; the
    model's .json records the observation options that `compare` applies."""
    import json

    from excavator_gym.rl import train_sb3
    from excavator_gym.rl.policy import SB3Policy

    out = tmp_path / "ppo.zip"
    conn = ["--endpoint", server.endpoint, "--server-id", server.server_id]
    common = ["--algo", "ppo", "--num-envs", "4", "--eval-every", "100000", "--eval-seeds", "1", "--out", str(out), *conn]
    # One PPO update of 4 x 256 steps, a checkpoint every 512 steps.
    assert train_sb3.main([*common, "--steps", "1024", "--tensorboard", str(tmp_path / "tb"), "--progress", "--checkpoint-every", "512"]) == 0
    events = list((tmp_path / "tb").rglob("events.out.tfevents.*"))
    assert events, list((tmp_path / "tb").rglob("*"))
    ckpts = sorted((tmp_path / "ppo_checkpoints").glob("ppo_*_steps.zip"))
    assert [c.name for c in ckpts] == ["ppo_1024_steps.zip", "ppo_512_steps.zip"]
    meta = json.loads(out.with_suffix(".zip.json").read_text())
    # The observation options and names that `compare` applies: the env's own, with the
    # previous residual's three entries after the plant's.
    ref = ExcavatorEnv(endpoint=server.endpoint, server_id=server.server_id, normalize=True, last_action=True)
    names = list(ref.observation_names)
    ref.close()
    assert meta["observation"]["normalize"] and meta["observation"]["last_action"]
    assert meta["observation"]["names"] == names and len(names) == ref.observation_space.shape[0]
    assert train_sb3.main([*common, "--steps", "2048", "--resume", str(ckpts[0])]) == 0
    p = SB3Policy(out)
    assert p.model.num_timesteps == 2048
    a = p(np.zeros((2, len(names) - 3), np.float32))  # the server's observations, before the last action
    assert a.shape == (2, 3) and np.all(np.abs(a) <= 1)
