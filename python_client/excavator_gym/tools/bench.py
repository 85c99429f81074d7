"""Steps per second of the client, side by side with Gymnasium's in-process environments
and EnvPool.

    excavator-bench [--seconds 3] [--json] [--sizes 1 16 64 256] [--async 256 128]

Measures, in one run on this machine: a single ``ExcavatorEnv`` (direct and residual
mode), ``ExcavatorVectorEnv`` with N sessions (one batched request per step), and
Gymnasium's ``Pendulum-v1`` (and ``Hopper-v5`` and ``HalfCheetah-v5`` when mujoco is
installed) as a single env and as a ``SyncVectorEnv`` of the same sizes. Actions are
random in [-0.3, 0.3] (residual mode for the vector env); episodes that end are reset, as
in training.

Then with a policy in the loop (:class:`MatmulPolicy`, a small numpy MLP standing in for
inference, so that overlapping it with the server's step shows): ``ExcavatorVectorEnv``
of ``--async N B`` sessions stepped synchronously (``step``) and asynchronously
(``send``/``recv`` of ``B`` at a time: the server steps one group while the policy runs on
the other), and as peers, where ``envpool`` is importable (the ``[bench]`` extra),
EnvPool's ``HalfCheetah-v5`` with N envs and 2 threads stepped synchronously (``send`` and
``recv`` of all), and Gymnasium's in-process ``HalfCheetah-v5`` (with mujoco) and
``Pendulum-v1`` as ``SyncVectorEnv``s of N, each with the same policy. The ratios printed
last are ours over EnvPool's HalfCheetah and over the in-process Pendulum. The policy runs
with BLAS on one thread (``threadpoolctl``, in the ``[bench]`` extra): on a 2-core machine
OpenBLAS's default threads spin against the server's and the overlap turned into a loss
(0.3-0.8x where one thread gave 2.0-2.3x).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import time

import gymnasium as gym
import numpy as np

from .cli import add_connection_args, connection_kwargs
from ..env import ExcavatorEnv
from ..vector import ExcavatorVectorEnv


def _timed(step, seconds: float) -> tuple[int, float]:
    n, t0 = 0, time.perf_counter()
    while True:
        n += step()
        dt = time.perf_counter() - t0
        if dt >= seconds:
            return n, dt


def bench_single(env, seconds: float) -> float:
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    acts = rng.uniform(-0.3, 0.3, size=(1024,) + env.action_space.shape).astype(env.action_space.dtype)
    k = [0]

    def step():
        _, _, te, tr, _ = env.step(acts[k[0] % 1024])
        k[0] += 1
        if te or tr:
            env.reset()
        return 1

    step()
    n, dt = _timed(step, seconds)
    return n / dt


def bench_vector(venv, seconds: float) -> float:
    rng = np.random.default_rng(0)
    venv.reset(seed=0)
    acts = rng.uniform(-0.3, 0.3, size=(16,) + venv.action_space.shape).astype(np.float32)
    k = [0]

    def step():
        venv.step(acts[k[0] % 16])
        k[0] += 1
        return venv.num_envs

    step()
    n, dt = _timed(step, seconds)
    return n / dt


class MatmulPolicy:
    """``tanh`` MLP ``obs_dim -> hidden -> hidden -> act_dim`` in numpy, outputs scaled into
    ``[-scale, scale]``: what a small policy's inference costs, per row (fixed random
    weights)."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: int = 256, scale: float = 0.3, seed: int = 0):
        rng = np.random.default_rng(seed)
        self.w = [rng.standard_normal((a, b)) / np.sqrt(a) for a, b in ((obs_dim, hidden), (hidden, hidden), (hidden, act_dim))]
        self.scale = scale

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float64)
        for w in self.w[:-1]:
            x = np.tanh(x @ w)
        return (self.scale * np.tanh(x @ self.w[-1])).astype(np.float32)


def bench_policy_step(venv, policy, seconds: float) -> float:
    """Env steps/s of ``obs -> policy -> step`` on a Gymnasium ``VectorEnv``."""
    obs, _ = venv.reset(seed=0)
    state = [obs]

    def step():
        state[0] = venv.step(policy(state[0]))[0]
        return venv.num_envs

    step()
    n, dt = _timed(step, seconds)
    return n / dt


def bench_policy_async(venv, policy, seconds: float) -> float:
    """Env steps/s of ``recv -> policy -> send`` (EnvPool's loop) on an env with
    ``async_reset``, ``send`` and ``recv`` (``ExcavatorVectorEnv`` or an EnvPool env):
    each ``recv`` returns a batch of envs, ``info["env_id"]`` naming them."""
    venv.async_reset()

    def step():
        obs, _, _, _, info = venv.recv()
        ids = info["env_id"]
        venv.send(policy(obs), ids)
        return len(ids)

    for _ in range(4):
        step()
    n, dt = _timed(step, seconds)
    return n / dt


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="excavator-bench", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_connection_args(p)
    p.add_argument("--seconds", type=float, default=3.0, help="measuring time per row")
    p.add_argument("--sizes", type=int, nargs="+", default=[1, 16, 64, 256])
    p.add_argument("--async", dest="async_", type=int, nargs=2, default=[256, 128], metavar=("N", "B"),
                   help="the rows with a policy: N sub-environments, recv returning B at a time")
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    conn = connection_kwargs(a)
    single_conn = {**conn, "server_id": conn["server_id"][0] if conn["server_id"] else None}
    rows = []

    def add(name, n, rate):
        rows.append({"env": name, "num_envs": n, "steps_per_s": rate})
        print(f"{name:<46}{n:>6}{rate:>14,.0f}", file=sys.stderr)

    print(f"{'env':<46}{'N':>6}{'env steps/s':>14}", file=sys.stderr)
    for mode in ("direct", "residual"):
        env = ExcavatorEnv(mode=mode, **single_conn)
        try:
            add(f"ExcavatorEnv ({mode})", 1, bench_single(env, a.seconds))
        finally:
            env.close()
    for n in a.sizes:
        venv = ExcavatorVectorEnv(n, mode="residual", **conn)
        try:
            add("ExcavatorVectorEnv (residual)", n, bench_vector(venv, a.seconds))
        finally:
            venv.close()
    others = ["Pendulum-v1"]
    try:
        import mujoco  # noqa: F401

        others += ["Hopper-v5", "HalfCheetah-v5"]
    except ImportError:
        pass
    for name in others:
        env = gym.make(name)
        add(f"{name} (in process)", 1, bench_single(env, a.seconds))
        env.close()
        for n in a.sizes:
            venv = gym.make_vec(name, num_envs=n, vectorization_mode="sync")
            add(f"{name} SyncVectorEnv", n, bench_vector(venv, a.seconds))
            venv.close()
    rates = bench_with_policy(a, conn, add)
    print_ratios(rates, a.async_[0], rows)
    if a.json:
        print(json.dumps(rows))
    return 0


def one_blas_thread():
    """A context in which numpy's BLAS uses one thread (``threadpoolctl``), or, without
    threadpoolctl, nothing (and a note says so)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        print("(threadpoolctl not installed: BLAS keeps its default threads; set OPENBLAS_NUM_THREADS=1 or install the [bench] extra)", file=sys.stderr)
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def bench_with_policy(a, conn: dict, add) -> dict[str, float]:
    """The rows with :class:`MatmulPolicy` in the loop (see the module's docstring), BLAS on
    one thread; returns their rates by key."""
    with one_blas_thread():
        return _bench_with_policy(a, conn, add)


def _bench_with_policy(a, conn: dict, add) -> dict[str, float]:
    n, b = a.async_
    rates: dict[str, float] = {}
    venv = ExcavatorVectorEnv(n, mode="residual", **conn)
    try:
        policy = MatmulPolicy(venv.single_observation_space.shape[0], 3)
        rates["ours_sync"] = bench_policy_step(venv, policy, a.seconds)
        add("ExcavatorVectorEnv step + policy", n, rates["ours_sync"])
    finally:
        venv.close()
    venv = ExcavatorVectorEnv(n, mode="residual", batch_size=b, **conn)
    try:
        rates["ours_async"] = bench_policy_async(venv, policy, a.seconds)
        add(f"ExcavatorVectorEnv send/recv {b} + policy", n, rates["ours_async"])
    finally:
        venv.close()
    try:
        import envpool
    except ImportError:
        print(f"{'EnvPool HalfCheetah-v5':<46}{n:>6}{'(not installed: the [bench] extra)':>38}", file=sys.stderr)
    else:
        env = envpool.make("HalfCheetah-v5", env_type="gymnasium", num_envs=n, num_threads=2)
        try:
            cheetah = MatmulPolicy(env.observation_space.shape[-1], env.action_space.shape[-1], scale=1.0)
            rates["envpool"] = bench_policy_async(env, cheetah, a.seconds)
            add("EnvPool HalfCheetah-v5 send/recv all + policy", n, rates["envpool"])
        finally:
            env.close()
    names = ["Pendulum-v1"]
    try:
        import mujoco  # noqa: F401

        names.append("HalfCheetah-v5")
    except ImportError:
        pass
    for name in names:
        env = gym.make_vec(name, num_envs=n, vectorization_mode="sync")
        try:
            pol = MatmulPolicy(env.single_observation_space.shape[0], env.single_action_space.shape[0], scale=float(env.single_action_space.high.max()))
            rates[name] = bench_policy_step(env, pol, a.seconds)
            add(f"{name} SyncVectorEnv + policy", n, rates[name])
        finally:
            env.close()
    return rates


def print_ratios(rates: dict[str, float], n: int, rows: list) -> None:
    """Ours over EnvPool's HalfCheetah and over the in-process Pendulum, with the policy."""
    print(f"ratios, env steps/s with the policy, N = {n}:", file=sys.stderr)
    for ours, label in (("ours_async", "send/recv"), ("ours_sync", "step")):
        for peer, peer_label in (("envpool", "EnvPool HalfCheetah-v5"), ("Pendulum-v1", "Pendulum-v1 in process")):
            if ours in rates and peer in rates:
                r = rates[ours] / rates[peer]
                rows.append({"ratio": f"{ours}/{peer}", "value": r})
                print(f"  ExcavatorVectorEnv {label} / {peer_label}: {r:.2f}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
