"""Trains a linear residual policy on top of TDCSA-ISS with augmented random search.

    python -m excavator_gym.train_residual [--iterations 20] [--out out/residual_policy.npz]

Augmented random search (ARS V2-t, Mania, Guy & Recht 2018) with numpy only: each
iteration draws ``--directions`` random perturbations of the weights, runs every training
scenario with ``W + nu * delta`` and ``W - nu * delta`` in one ``ExcavatorVectorEnv`` (all
rollouts are sub-environments of one batched request per step), and moves ``W`` along
the best directions. Observations are normalised by running statistics. The objective is
the negative RMS vertical error (cm) averaged over the training scenarios, with common
random numbers: every rollout of an iteration uses the same episode seeds, which also draw
the scenarios' parameter variations.

The policy starts at zero, which is exactly the baseline; the first line printed is the
baseline's RMS on the training scenarios, and each iteration prints the current policy's.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from . import scenarios as sc
from .cli import add_connection_args, connection_kwargs
from .policy import LinearPolicy
from .rollout import run_episodes
from .vector import ExcavatorVectorEnv


class RunningStats:
    """Running mean and variance of observations (Welford, batched)."""

    def __init__(self, dim: int):
        self.n = 0
        self.mean = np.zeros(dim)
        self.m2 = np.zeros(dim)

    def push(self, x: np.ndarray) -> None:
        x = np.asarray(x, dtype=np.float64).reshape(-1, self.mean.size)
        m = x.shape[0]
        if m == 0:
            return
        bm = x.mean(axis=0)
        bv = x.var(axis=0)
        tot = self.n + m
        d = bm - self.mean
        self.mean = self.mean + d * m / tot
        self.m2 = self.m2 + bv * m + d**2 * self.n * m / tot
        self.n = tot

    @property
    def std(self) -> np.ndarray:
        if self.n < 2:
            return np.ones_like(self.mean)
        return np.maximum(np.sqrt(self.m2 / self.n), 1e-8)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m excavator_gym.train_residual", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_connection_args(p)
    p.add_argument("--out", default="out/residual_policy.npz", help="policy file to write (loaded by compare)")
    p.add_argument("--iterations", type=int, default=20)
    p.add_argument("--directions", type=int, default=8, help="random directions per iteration")
    p.add_argument("--top", type=int, default=4, help="best directions used in the update")
    p.add_argument("--step-size", type=float, default=0.0003, help="ARS step size alpha (small: the residual acts through TDC's M_bar = 0.008, a large lever)")
    p.add_argument("--noise", type=float, default=0.0003, help="perturbation scale nu")
    p.add_argument("--scenarios", default="default", help="'default' (excavator_gym.scenarios.TRAIN_SCENARIOS) or a JSON file")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)

    train = sc.TRAIN_SCENARIOS if a.scenarios == "default" else [s for s, _ in sc.load_file(a.scenarios)]
    S, K = len(train), a.directions
    top = min(a.top, K)
    rng = np.random.default_rng(a.seed)
    # Sub-environments: [direction k][sign +/-][scenario s], then the current policy on each scenario.
    layout = [(k, sign, s) for k in range(K) for sign in (0, 1) for s in range(S)] + [(-1, 0, s) for s in range(S)]
    venv = ExcavatorVectorEnv(len(layout), mode="residual", scenario=[train[s] for _, _, s in layout], **connection_kwargs(a))
    obs_dim = venv.single_observation_space.shape[0]
    W = np.zeros((3, obs_dim))
    stats = RunningStats(obs_dim)
    dirs_idx = np.array([k for k, _, _ in layout])
    sign_of = np.array([(+1.0 if sg == 0 else -1.0) for _, sg, _ in layout])
    history = []
    t0 = time.perf_counter()
    try:
        # The baseline on the training scenarios (the zero policy, the starting point).
        base_seeds = [a.seed * 1000 + s for _, _, s in layout]
        def zero(o):
            stats.push(o)  # the normalisation starts from the baseline's states
            return np.zeros((len(layout), 3))

        eps = run_episodes(venv, zero, base_seeds)
        base_rms = float(np.mean([eps[len(layout) - S + s].metrics()["rms_vertical_error_cm"] for s in range(S)]))
        print(f"baseline TDCSA-ISS: mean RMS vertical error {base_rms:.4f} cm on {S} training scenarios", file=sys.stderr)
        best = (base_rms, W.copy(), stats.mean.copy(), stats.std.copy())
        for it in range(1, a.iterations + 1):
            delta = rng.standard_normal((K, 3, obs_dim))
            mean, std = stats.mean.copy(), stats.std.copy()
            Ws = np.concatenate([W[None] + a.noise * sign_of[: 2 * K * S, None, None] * delta[dirs_idx[: 2 * K * S]], np.repeat(W[None], S, axis=0)])
            seeds = [int(x) for x in rng.integers(0, 2**62, size=S)]
            ep_seeds = [seeds[s] for _, _, s in layout]
            seen = []

            def act(o):
                seen.append(o)
                x = (o - mean) / std
                return np.clip(np.einsum("nij,nj->ni", Ws, x), -1.0, 1.0)

            eps = run_episodes(venv, act, ep_seeds)
            for o in seen:
                stats.push(o)
            rms = np.array([e.metrics()["rms_vertical_error_cm"] for e in eps])
            r = -rms[: 2 * K * S].reshape(K, 2, S).mean(axis=2)  # (K, 2): +, -
            cur = float(rms[2 * K * S:].mean())
            if cur < best[0]:
                best = (cur, W.copy(), mean, std)
            order = np.argsort(-np.maximum(r[:, 0], r[:, 1]))[:top]
            sigma = r[order].std() + 1e-12
            step = (a.step_size / (top * sigma)) * np.einsum("k,kij->ij", r[order, 0] - r[order, 1], delta[order])
            # W acts on normalised observations; keep it when the statistics update.
            W = W + step
            history.append({"iteration": it, "rms_cm": cur, "best_direction_rms_cm": float(-r.max())})
            print(f"iteration {it:3d}/{a.iterations}: policy RMS {cur:.4f} cm (baseline {base_rms:.4f}), best direction {-r.max():.4f} cm, {time.perf_counter() - t0:6.1f} s", file=sys.stderr)
    finally:
        venv.close()
    best_rms, W_best, mean_best, std_best = best
    meta = {
        "algorithm": "ARS V2-t (numpy)", "iterations": a.iterations, "directions": K, "top": top,
        "step_size": a.step_size, "noise": a.noise, "train_scenarios": train,
        "baseline_rms_cm": base_rms, "policy_rms_cm": best_rms, "history": history,
    }
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    LinearPolicy(W_best, mean_best, std_best, meta).save(out)
    print(json.dumps({"out": str(out), "baseline_rms_cm": base_rms, "policy_rms_cm": best_rms}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
