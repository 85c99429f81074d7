"""Trains a residual policy on top of TDCSA-ISS with stable-baselines3 PPO or SAC
(``pip install 'excavator-gym[sb3]'``; torch on CPU is enough, see docs/python.md).

    excavator-train-sb3 --algo ppo [--budget-s 1200] [--num-envs 64] [--out out/ppo_policy.zip]
                        [--tensorboard DIR] [--progress] [--checkpoint-every N] [--resume FILE]

The environment is :class:`~excavator_gym.sb3.ExcavatorSB3VecEnv` (one batched request
per step) in residual mode over ``scenarios.TRAIN_SCENARIOS`` (the sub-environments
cycle through them), with the client's observation normalisation (``normalize=True``:
the fixed scales of ``excavator_gym.spaces.NORMALIZATION``, no running statistics to
save) and the previous residual in the observation (``last_action=True``), wrapped in
``VecMonitor``. The reward is the scenario's (the ``tracking`` reward by default; its
per-step differences are large enough that no ``VecNormalize`` of the reward is used).
The recipe (:data:`RECIPES`; SB3's defaults otherwise):

- PPO: 64 envs x ``n_steps=256`` (16,384 samples per update), ``batch_size=2048``,
  ``n_epochs=10``, ``gamma=0.99``, ``gae_lambda=0.95``, ``log_std_init=ln 0.3``
  (exploration std 0.3 of the residual's authority: kept on the validation scenarios over
  0.2; docs/results.md), two layers of 128;
- SAC: 16 envs, ``learning_starts=10_000``, ``train_freq=1``, ``gradient_steps=1``
  (one gradient step per vector step of 16 samples: chosen on the validation scenarios over
  two, which learned less in 10 minutes from half the samples; docs/results.md),
  ``batch_size=512``,
  ``ent_coef="auto_0.05"`` (a small initial entropy weight: SAC's default 1.0 against a
  per-step reward of order 0.1 keeps the policy random), two layers of 256;
- one torch thread (the server needs the other core here).

Every ``--eval-every`` steps (the recipe's: PPO 100,000, SAC 10,000, about every 15-40 s
of training at their rates on this machine, so that SAC's 300,000 steps in 20 minutes are
judged 30 times, not 3) the deterministic policy runs the evaluation scenarios
(``--eval-scenarios validation``, the default: ``scenarios.VALIDATION_SCENARIOS``, so that
no choice sees the held-out set; or ``train``) on fixed
seeds (``--eval-seeds``), next to the baseline on the same seeds; each improvement of the
score (as in ``train_residual``: the mean over those episodes of the policy's RMS vertical
error over the baseline's, episodes on which the baseline terminated left out) is saved to
``--out`` at once (``compare --policy`` loads it, with the observation options from
``--out`` + ``.json``). The run stops at ``--budget-s`` or ``--steps``; Ctrl-C or SIGTERM
stops it with the best policy saved.

Comforts: ``--tensorboard DIR`` logs SB3's scalars (``tensorboard --logdir DIR``) plus
``excavator/score`` and each reward term's mean; ``--progress`` shows SB3's progress bar
(tqdm and rich, in the ``[sb3]`` extra); ``--checkpoint-every N`` saves the model every N
env steps to ``<out stem>_checkpoints/`` (SAC's replay buffer too, with
``--checkpoint-replay``); ``--resume FILE`` continues from a saved model (its step count
and, for SAC, ``FILE`` less ``.zip`` plus ``_replay_buffer.pkl`` when present).
"""

from __future__ import annotations

import argparse
import copy
import json
import math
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

#: The settings of each algorithm: the env's options and the model's keyword arguments.
RECIPES = {
    "ppo": {
        "num_envs": 64,
        "eval_every": 100_000,
        "env": {"normalize": True, "last_action": True},
        "model": {
            "n_steps": 256, "batch_size": 2048, "n_epochs": 10, "gamma": 0.99, "gae_lambda": 0.95,
            "learning_rate": 3e-4, "clip_range": 0.2,
            "policy_kwargs": {"log_std_init": math.log(0.3), "net_arch": [128, 128]},
        },
    },
    "sac": {
        "num_envs": 16,
        "eval_every": 10_000,
        "env": {"normalize": True, "last_action": True},
        "model": {
            "learning_starts": 10_000, "train_freq": 1, "gradient_steps": 1, "batch_size": 512,
            "ent_coef": "auto_0.05", "learning_rate": 3e-4, "gamma": 0.99,
            "policy_kwargs": {"net_arch": [256, 256]},
        },
    },
}


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="excavator-train-sb3", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_connection_args(p)
    p.add_argument("--algo", choices=tuple(RECIPES), default="ppo")
    p.add_argument("--out", default=None, help="policy file (default out/<algo>_policy.zip)")
    p.add_argument("--num-envs", type=int, default=None, help="sub-environments (default: the recipe's, PPO 64, SAC 16)")
    p.add_argument("--budget-s", type=float, default=1200.0, help="wall-clock budget, s")
    p.add_argument("--steps", type=int, default=100_000_000, help="most env steps (a resumed run counts its earlier steps)")
    p.add_argument("--eval-every", type=int, default=None,
                   help="env steps between evaluations on fixed seeds (default: the recipe's, PPO 100,000, SAC 10,000: "
                        "about every 15-40 s at their rates here)")
    p.add_argument("--eval-seeds", type=int, default=2)
    p.add_argument("--eval-scenarios", choices=("train", "validation"), default="validation",
                   help="what the kept model is chosen on: VALIDATION_SCENARIOS (default) or the training scenarios")
    p.add_argument("--hyperparams", nargs="+", default=[], metavar="KEY=VALUE",
                   help="override the recipe's model settings, e.g. gradient_steps=1 policy_kwargs.log_std_init=-1.6 "
                        "(VALUE as JSON, else a string; a dotted KEY sets a nested entry)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--tensorboard", metavar="DIR", default=None, help="TensorBoard log directory (SB3's tensorboard_log)")
    p.add_argument("--progress", action="store_true", help="SB3's progress bar (tqdm, rich)")
    p.add_argument("--checkpoint-every", type=int, default=0, metavar="N", help="save the model every N env steps (0: never)")
    p.add_argument("--checkpoint-replay", action="store_true", help="SAC: save the replay buffer with each checkpoint")
    p.add_argument("--resume", metavar="FILE", default=None, help="continue training a saved model (.zip)")
    p.add_argument("--no-normalize", action="store_true", help="physical observation units, not the client's normalisation")
    p.add_argument("--no-last-action", action="store_true", help="leave the previous residual out of the observation")
    return p.parse_args(argv)


def with_hyperparams(model: dict, overrides: list[str]) -> dict:
    """``model`` (a recipe's model settings) with ``KEY=VALUE`` overrides applied: VALUE
    parsed as JSON where it is JSON (``1``, ``3e-4``, ``[64, 64]``, ``"auto_0.01"``), else
    taken as a string; a dotted KEY (``policy_kwargs.log_std_init``) sets a nested entry."""
    out = copy.deepcopy(model)
    for item in overrides:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise SystemExit(f"--hyperparams {item!r}: expected KEY=VALUE")
        try:
            value = json.loads(text)
        except json.JSONDecodeError:
            value = text
        *path, last = key.split(".")
        d = out
        for k in path:
            d = d.setdefault(k, {})
            if not isinstance(d, dict):
                raise SystemExit(f"--hyperparams {item!r}: {k} is not a table of settings")
        d[last] = value
    return out


def main(argv: list[str] | None = None) -> int:
    a = parse_args(argv)
    import torch
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
    from stable_baselines3.common.vec_env import VecMonitor

    from ..sb3 import ExcavatorSB3VecEnv

    torch.set_num_threads(1)
    recipe = dict(RECIPES[a.algo])
    recipe["model"] = with_hyperparams(recipe["model"], a.hyperparams)
    num_envs = a.num_envs or recipe["num_envs"]
    eval_every = a.eval_every or recipe["eval_every"]
    env_opts = dict(recipe["env"])
    if a.no_normalize:
        env_opts["normalize"] = False
    if a.no_last_action:
        env_opts["last_action"] = False
    out = Path(a.out or f"out/{a.algo}_policy.zip")
    out.parent.mkdir(parents=True, exist_ok=True)
    conn = connection_kwargs(a)
    train = sc.TRAIN_SCENARIOS
    scen = [train[i % len(train)] for i in range(num_envs)]
    env = VecMonitor(ExcavatorSB3VecEnv(num_envs, mode="residual", scenario=scen, **env_opts, **conn))
    env.seed(a.seed)
    if a.eval_scenarios == "validation":
        eval_set = [s for s, _ in sc.VALIDATION_SCENARIOS]
    else:
        eval_set = list(train)
    evals = [(s, e) for s in range(len(eval_set)) for e in range(a.eval_seeds)]
    eval_seeds = [1_000_003 * (a.seed + 1) + 7919 * s + e for s, e in evals]
    eval_env = ExcavatorVectorEnv(len(evals), mode="residual", scenario=[eval_set[s] for s, _ in evals], **env_opts, **conn)
    obs_map = eval_env._obs_map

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

    print(f"baseline TDCSA-ISS: mean RMS {base_cm:.4f} cm on the {a.eval_scenarios} scenarios x {a.eval_seeds} fixed seeds ({int(base_term.sum())} terminated, left out); score = policy RMS / baseline RMS per episode", file=sys.stderr)
    cls = PPO if a.algo == "ppo" else SAC
    if a.resume:
        model = cls.load(a.resume, env=env, device="cpu", tensorboard_log=a.tensorboard)
        buf = Path(a.resume.removesuffix(".zip") + "_replay_buffer.pkl")
        if a.algo == "sac" and buf.exists():
            model.load_replay_buffer(str(buf))
        print(f"resumed {a.resume} at {model.num_timesteps:,} steps", file=sys.stderr)
    else:
        kwargs = copy.deepcopy(recipe["model"])  # SB3 writes into policy_kwargs
        if a.algo == "ppo":  # a minibatch no larger than the rollout of fewer envs
            kwargs["batch_size"] = min(kwargs["batch_size"], kwargs["n_steps"] * num_envs)
        model = cls("MlpPolicy", env, seed=a.seed, device="cpu", verbose=0, tensorboard_log=a.tensorboard, **kwargs)
    t0 = time.perf_counter()
    state = {"best": 1.0, "next_eval": model.num_timesteps + eval_every, "saved": False, "history": []}

    def save_meta():
        meta = {
            "algorithm": a.algo, "baseline_rms_cm": base_cm, "policy_score": state["best"], "eval_scenarios": a.eval_scenarios,
            "history": state["history"], "recipe": {**copy.deepcopy(recipe["model"]), "num_envs": num_envs, "eval_every": eval_every},
            "observation": {**env_opts, "names": list(obs_map.names), "centre": obs_map.centre.tolist(), "scale": obs_map.scale.tolist()},
        }
        Path(str(out) + ".json").write_text(json.dumps(meta, default=str))

    class Budget(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps >= state["next_eval"]:
                state["next_eval"] += eval_every
                score = evaluate(lambda o: self.model.predict(np.asarray(o, np.float32), deterministic=True)[0])
                improved = score < state["best"]
                state["history"].append({"steps": self.num_timesteps, "score": score, "elapsed_s": time.perf_counter() - t0})
                self.logger.record("excavator/score", score)
                if improved:
                    state["best"] = score
                    tmp = out.with_name(out.stem + ".tmp.zip")
                    self.model.save(str(tmp))
                    os.replace(tmp, out)
                    state["saved"] = True
                    save_meta()
                ep = [e["r"] for e in self.model.ep_info_buffer] if self.model.ep_info_buffer else [float("nan")]
                print(f"{self.num_timesteps:>10,} steps, {time.perf_counter() - t0:6.0f} s: policy {score:.4f} x baseline RMS on fixed seeds (best {state['best']:.4f}){' *saved' if improved else ''}; mean episode return {np.mean(ep):.1f}", file=sys.stderr)
            infos = self.locals.get("infos") or []
            if infos and "reward_terms" in infos[0]:
                terms = np.mean([i["reward_terms"] for i in infos], axis=0)
                for name, v in zip(("vertical", "joint", "command_rate"), terms):
                    self.logger.record_mean(f"excavator/cost_{name}", float(v))
            return time.perf_counter() - t0 < a.budget_s

    callbacks = [Budget()]
    if a.checkpoint_every > 0:
        ckpt_dir = out.with_name(out.stem + "_checkpoints")
        callbacks.append(CheckpointCallback(
            save_freq=max(1, a.checkpoint_every // num_envs), save_path=str(ckpt_dir), name_prefix=a.algo,
            save_replay_buffer=a.checkpoint_replay,
        ))

    def on_term(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, on_term)
    stop = "budget"
    try:
        # --steps counts from the start of the first run: a resumed run trains the rest.
        model.learn(total_timesteps=max(1, a.steps - (model.num_timesteps if a.resume else 0)), callback=CallbackList(callbacks), progress_bar=a.progress,
                    reset_num_timesteps=not a.resume, tb_log_name=a.algo)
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
