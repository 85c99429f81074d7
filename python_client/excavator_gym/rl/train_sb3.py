"""Trains a residual policy on top of TDCSA-ISS with stable-baselines3 PPO or SAC
(``pip install 'excavator-gym[sb3]'``; torch on CPU is enough, see docs/python.md).

    excavator-train-sb3 --algo ppo [--budget-s 1200] [--num-envs 64] [--out out/ppo_policy.zip]

The environment is :class:`~excavator_gym.sb3.ExcavatorSB3VecEnv` (one batched request
per step) in residual mode over ``scenarios.TRAIN_SCENARIOS`` (the sub-environments
cycle through them), wrapped in ``VecMonitor`` only: observations are in physical units
within about +/-10 and the reward in [0, 1], so no ``VecNormalize``. SB3's default
hyperparameters, except (the recipe):

- PPO: ``n_steps=256`` (x 64 envs = 16,384 samples per update), ``batch_size=1024``,
  ``log_std_init=-1`` (exploration std 0.37 of the residual's authority);
- SAC: ``learning_starts=10_000``, ``train_freq=1``, ``gradient_steps=1`` (one gradient
  step per vector step of all envs), ``batch_size=1024``;
- one torch thread (the server needs the other core here).

Every ``--eval-every`` steps the deterministic policy runs every training scenario on
fixed seeds (``--eval-seeds``), next to the baseline on the same seeds; each improvement
of the score (as in ``train_residual``: the mean over those episodes of the policy's RMS
vertical error over the baseline's, episodes on which the baseline terminated left out) is
saved to ``--out`` at once (``compare --policy`` loads it). The run stops at ``--budget-s`` or ``--steps``; Ctrl-C or SIGTERM stops it with the
best policy saved.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np

from .. import scenarios as sc
from ..tools.cli import add_connection_args, connection_kwargs
from .rollout import episode_cost, run_episodes
from ..vector import ExcavatorVectorEnv


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="excavator-train-sb3", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_connection_args(p)
    p.add_argument("--algo", choices=("ppo", "sac"), default="ppo")
    p.add_argument("--out", default=None, help="policy file (default out/<algo>_policy.zip)")
    p.add_argument("--num-envs", type=int, default=64)
    p.add_argument("--budget-s", type=float, default=1200.0, help="wall-clock budget, s")
    p.add_argument("--steps", type=int, default=100_000_000, help="most env steps")
    p.add_argument("--eval-every", type=int, default=100_000, help="env steps between evaluations on fixed seeds")
    p.add_argument("--eval-seeds", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)

    import torch
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecMonitor

    from ..sb3 import ExcavatorSB3VecEnv

    torch.set_num_threads(1)
    out = Path(a.out or f"out/{a.algo}_policy.zip")
    out.parent.mkdir(parents=True, exist_ok=True)
    conn = connection_kwargs(a)
    train = sc.TRAIN_SCENARIOS
    scen = [train[i % len(train)] for i in range(a.num_envs)]
    env = VecMonitor(ExcavatorSB3VecEnv(a.num_envs, mode="residual", scenario=scen, **conn))
    env.seed(a.seed)
    evals = [(s, e) for s in range(len(train)) for e in range(a.eval_seeds)]
    eval_seeds = [1_000_003 * (a.seed + 1) + 7919 * s + e for s, e in evals]
    eval_env = ExcavatorVectorEnv(len(evals), mode="residual", scenario=[train[s] for s, _ in evals], **conn)

    def rollout(policy):
        eps = run_episodes(eval_env, policy, eval_seeds)
        return np.array([e.metrics()["rms_vertical_error_cm"] for e in eps]), np.array([e.terminated for e in eps], dtype=float)

    # Selection as in train_residual: the mean over the fixed episodes of the policy's RMS
    # over the baseline's on the same episode (draws on which the baseline terminated left
    # out), so that a few hard parameter draws do not decide which model is kept.
    base_rms, base_term = rollout(lambda o: np.zeros((len(o), 3)))
    _, keep = episode_cost(base_rms, base_term, base_rms, base_term)
    base_cm = float(base_rms.mean())

    def evaluate(policy) -> float:
        rms, term = rollout(policy)
        cost, _ = episode_cost(rms, term, base_rms, base_term)
        return float(cost[keep].mean())

    base = 1.0
    print(f"baseline TDCSA-ISS: mean RMS {base_cm:.4f} cm on the training scenarios x {a.eval_seeds} fixed seeds ({int(base_term.sum())} terminated, left out); score = policy RMS / baseline RMS per episode", file=sys.stderr)
    if a.algo == "ppo":
        model = PPO("MlpPolicy", env, n_steps=256, batch_size=1024, policy_kwargs={"log_std_init": -1.0}, seed=a.seed, device="cpu", verbose=0)
    else:
        model = SAC("MlpPolicy", env, learning_starts=10_000, train_freq=1, gradient_steps=1, batch_size=1024, seed=a.seed, device="cpu", verbose=0)
    t0 = time.perf_counter()
    state = {"best": base, "next_eval": a.eval_every, "saved": False, "history": []}

    def save_meta():
        Path(str(out) + ".json").write_text(json.dumps({"algorithm": a.algo, "baseline_rms_cm": base_cm, "policy_score": state["best"], "history": state["history"]}))

    class Budget(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps >= state["next_eval"]:
                state["next_eval"] += a.eval_every
                rms = evaluate(lambda o: self.model.predict(np.asarray(o, np.float32), deterministic=True)[0])
                improved = rms < state["best"]
                state["history"].append({"steps": self.num_timesteps, "score": rms, "elapsed_s": time.perf_counter() - t0})
                if improved:
                    state["best"] = rms
                    tmp = out.with_name(out.stem + ".tmp.zip")
                    self.model.save(str(tmp))
                    os.replace(tmp, out)
                    state["saved"] = True
                    save_meta()
                ep = [e["r"] for e in self.model.ep_info_buffer] if self.model.ep_info_buffer else [float("nan")]
                print(f"{self.num_timesteps:>10,} steps, {time.perf_counter() - t0:6.0f} s: policy {rms:.4f} x baseline RMS on fixed seeds (best {state['best']:.4f}){' *saved' if improved else ''}; mean episode return {np.mean(ep):.1f}", file=sys.stderr)
            return time.perf_counter() - t0 < a.budget_s

    def on_term(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, on_term)
    stop = "budget"
    try:
        model.learn(total_timesteps=a.steps, callback=Budget())
    except KeyboardInterrupt:
        stop = "interrupted"
        print("interrupted", file=sys.stderr)
    finally:
        env.close()
        eval_env.close()
    if not state["saved"]:
        # Never better than the baseline on the fixed seeds: save the last model anyway,
        # so the run leaves a policy to compare.
        model.save(str(out))
    save_meta()
    print(json.dumps({"out": str(out), "baseline_rms_cm": base_cm, "policy_score": state["best"], "improved": state["saved"], "steps": int(model.num_timesteps), "stopped_by": stop, "elapsed_s": time.perf_counter() - t0}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
