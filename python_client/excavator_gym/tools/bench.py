"""Steps per second of the client, side by side with Gymnasium's in-process environments.

    excavator-bench [--seconds 3] [--json] [--sizes 1 16 64 256]

Measures, in one run on this machine: a single ``ExcavatorEnv`` (direct and residual
mode), ``ExcavatorVectorEnv`` with N sessions (one batched request per step), and
Gymnasium's ``Pendulum-v1`` (and ``Hopper-v5`` when mujoco is installed) as a single env
and as a ``SyncVectorEnv`` of the same sizes. Actions are random in [-0.3, 0.3] (residual
mode for the vector env); episodes that end are reset, as in training.
"""

from __future__ import annotations

import argparse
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


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="excavator-bench", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_connection_args(p)
    p.add_argument("--seconds", type=float, default=3.0, help="measuring time per row")
    p.add_argument("--sizes", type=int, nargs="+", default=[1, 16, 64, 256])
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    conn = connection_kwargs(a)
    single_conn = {**conn, "server_id": conn["server_id"][0] if conn["server_id"] else None}
    rows = []

    def add(name, n, rate):
        rows.append({"env": name, "num_envs": n, "steps_per_s": rate})
        print(f"{name:<34}{n:>6}{rate:>14,.0f}", file=sys.stderr)

    print(f"{'env':<34}{'N':>6}{'env steps/s':>14}", file=sys.stderr)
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

        others.append("Hopper-v5")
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
    if a.json:
        print(json.dumps(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
