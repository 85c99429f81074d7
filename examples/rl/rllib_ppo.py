"""PPO from RLlib (new API stack) on the excavator task in residual mode, on one machine
or on a Ray cluster of several.

    pip install -e 'python_client[rllib]' 'gymnasium==1.2.2'   # Ray, torch; Ray pins gymnasium
    excavator serve &                                          # tcp/127.0.0.1:7447
    python examples/rl/rllib_ppo.py [--iterations 20] [--env-runners 2] [--envs-per-runner 128]

(`make test-rllib` makes that venv, `.venv-rllib`, and runs this for 10 iterations.) Each
iteration prints one JSON line: the critic's error on fresh episodes (``vf_error_fresh``:
the critic as it was before the iteration against the discounted returns that the
iteration's episodes got, which it has not trained on), RLlib's value loss (that of the
iteration's last minibatch against the GAE targets, the critic having learned on the
iteration's batch by then) and
explained variance, the mean episode return (in the env's reward units), the episodes
completed, and the env steps per second while sampling (steps of all runners over the
slowest runner's ``sample()`` time, timed in the runners: RLlib's own ``sample`` timer is
an exponential average over iterations).

**The env.** Each env runner builds one ``ExcavatorVectorEnv`` of ``--envs-per-runner``
sessions (``gym_env_vectorize_mode="VECTOR_ENTRY_POINT"``: one batched request per step
for all of them, not one request per sub-environment), in a process that never imported
``excavator_gym``: the registered creator below imports it. Which server a runner uses:
``EXCAVATOR_ENDPOINT`` in the runner's environment (inherited from the ``ray start`` that
started its node), else ``--endpoint``; ``EXCAVATOR_ZENOH_CONFIG`` names a zenoh JSON5
file instead (a router, TLS).

**Sampling throughput.** An env runner's time goes to RLlib's per-step Python work
(connectors, the episode bookkeeping of every sub-environment) and to the server's
stepping; the per-step part is fixed, so many sessions per runner amortise it, and two
runners keep the server busy while each does its Python work. Measured on the 2-core
development machine beside other jobs (load average 4-5; 100-step fragments; with RLlib's
per-row clipping gone, ``infos`` still there): a local runner of 32 sessions 4,300 env
steps/s, 64 7,600, 256 11,000-13,000; two runners of 64, 8,200-10,000; two of 128,
16,000-18,000. Two costs were removed: RLlib clips each row's action in Python
(``clip_actions`` / ``normalize_actions``, 2 ms a step at 32 sessions), here one
``np.clip`` of the batch does it (the same clip to [-1, 1]); and RLlib keeps every step's
``infos`` dict in its episodes and ships them to the learner (230,400 steps took 57 s to
sample with them, 17 s without, under different loads), here the runner's env returns
none (:class:`NoInfos`; ``excavator-compare`` reports the errors). Torch in a runner uses
one thread (Ray sets ``OMP_NUM_THREADS`` from ``num_cpus_per_env_runner``); a runner in
the driver (``--env-runners 0``) shares torch's threads with the learner, and with two
threads beside the server a forward pass of 32 observations took 33 ms.

**Settings that matter here.**
- ``rollout_fragment_length`` is one episode (``--fragment``, 900 steps), so every
  iteration completes an episode on every sub-environment (with RLlib's automatic
  fragment of 8192 / 16 = 512 steps, half the iterations finished none: ``nan`` returns).
  With 2 runners x 128 sessions an iteration is 230,400 steps: ``--epochs 2`` over
  minibatches of 8,192 (56 gradient steps) keeps the learner's share of an iteration at
  about half on two cores.
- **The value target's scale.** The learner sees the reward times ``1 - gamma``
  (``--reward-scale``), so a value, the discounted sum of rewards in [0, 1] per step, lies
  in [0, 1]: a network at its initial scale fits it within the first iteration under Adam
  at ``lr`` 3e-4, where unscaled values of about 40-70 (``0.4-0.7 / (1 - 0.99)``) took
  Adam hundreds of steps to reach (each step moves an output by about ``lr`` per weight).
  The value head's output starts at 0.5 (``--vf-bias-init``), the middle of that range,
  so the first iteration's GAE targets are not bootstrapped from a critic at 0 (which
  made them about ``r / (1 - gamma lambda)``, 7 instead of 40). ``vf_clip_param=inf``:
  RLlib clips each sample's squared value error at ``vf_clip_param`` (default 10), which
  pinned the unscaled loss at 10; ``vf_loss_coeff`` is left at 1: with separate value and
  policy networks (``vf_share_layers=False``) and Adam, scaling the value loss changes no
  step. RLlib's ``episode_return_mean`` is in the scaled units; the printed
  ``episode_return_mean`` is divided back.
- **Exploration.** A state-independent log std (``free_log_std``, as SB3's and CleanRL's
  PPO), starting at std 0.3 (``--initial-std``, the SB3 recipe's ``log_std_init``); RLlib's
  default starts at std 1, whose noise costs more return (about 220 of 900) than the
  tracking that matters is worth (docs/task.md#reward).
- The observation is the client's fixed normalisation plus the previous residual
  (``normalize=True``, ``last_action=True``), so no connector keeps running statistics.

**Several machines** (docs/python.md#rllib-on-several-machines): start a Ray head and
workers, one ``excavator serve`` beside each worker (its runners reach it on loopback),
and give each worker node a custom resource so that runners spread over them:

    # on every worker host
    excavator serve --listen tcp/127.0.0.1:7447 &
    ray start --address HEAD:6379 --resources '{"excavator_server": 1}'
    # on the head
    python examples/rl/rllib_ppo.py --ray-address auto --env-runners 2 --runner-resource excavator_server

Or servers anywhere behind a zenoh router (``excavator router``; with the secure recipe
of docs/serve.md when it crosses hosts): ``EXCAVATOR_ZENOH_CONFIG=client.json5`` on the
runners' hosts, and each runner's vector env spreads its sessions over every server the
router knows.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

import gymnasium


def make_env(ctx):
    """The env creator RLlib calls in each env runner: an ``ExcavatorVectorEnv`` of
    ``ctx["num_envs"]`` sessions on the runner's own server (``EXCAVATOR_ENDPOINT``, or
    ``EXCAVATOR_ZENOH_CONFIG``, else ``ctx["endpoint"]``), its actions clipped to [-1, 1]
    as a batch, no ``infos``, and the reward times ``ctx["reward_scale"]``."""
    import excavator_gym  # registers the env, in the runner's process
    from excavator_gym.scenarios import TRAIN_SCENARIOS
    from gymnasium.wrappers.vector import TransformAction, TransformReward

    cfg = dict(ctx)
    n = int(cfg.pop("num_envs", 1))
    scale = float(cfg.pop("reward_scale", 1.0))
    scenario = cfg.pop("scenario", None)
    if scenario is None:
        scenario = [TRAIN_SCENARIOS[i % len(TRAIN_SCENARIOS)] for i in range(n)]
    elif isinstance(scenario, list):
        scenario = [scenario[i % len(scenario)] for i in range(n)]
    endpoint = os.environ.get("EXCAVATOR_ENDPOINT") or cfg.pop("endpoint", None)
    cfg.pop("endpoint", None)
    config = os.environ.get("EXCAVATOR_ZENOH_CONFIG")
    conn = {"config": config} if config else {"endpoint": endpoint}
    venv = excavator_gym.ExcavatorVectorEnv(n, scenario=scenario, max_episode_steps=excavator_gym.MAX_EPISODE_STEPS, **conn, **cfg)
    venv = NoInfos(TransformAction(venv, clip_to_unit))
    return venv if scale == 1.0 else TransformReward(venv, lambda r: scale * r)


def clip_to_unit(actions):
    """The sampled Gaussian actions clipped to the action space's [-1, 1] (what RLlib's
    ``normalize_actions`` does for a [-1, 1] box, row by row), the whole batch at once."""
    import numpy as np

    return np.clip(actions, -1.0, 1.0)


class NoInfos(gymnasium.vector.VectorWrapper):
    """The vector env without its ``infos``: RLlib keeps every step's info dict in its
    episodes and ships them from the env runners to the learner, for nothing here."""

    def reset(self, **kwargs):
        obs, _ = self.env.reset(**kwargs)
        return obs, {}

    def step(self, actions):
        obs, rewards, terminated, truncated, _ = self.env.step(actions)
        return obs, rewards, terminated, truncated, {}


def module_class():
    """RLlib's default PPO module with a state-independent log std (``free_log_std``)
    that starts at ``model_config["log_std_init"]`` and a value head whose output starts
    at ``model_config["vf_bias_init"]`` (its last layer's bias)."""
    import torch
    from ray.rllib.algorithms.ppo.torch.default_ppo_torch_rl_module import DefaultPPOTorchRLModule

    class InitialisedPPOModule(DefaultPPOTorchRLModule):
        def setup(self):
            super().setup()
            log_std = self.model_config.get("log_std_init")
            bias = self.model_config.get("vf_bias_init")
            with torch.no_grad():
                if log_std is not None:
                    self.pi.log_std.fill_(float(log_std))
                if bias is not None and hasattr(self, "vf"):  # an inference-only module has none
                    [m for m in self.vf.modules() if isinstance(m, torch.nn.Linear)][-1].bias.fill_(float(bias))

    return InitialisedPPOModule


#: Whole episodes each env runner keeps per iteration for the critic's error on fresh
#: episodes (:func:`fresh_value_error`).
PROBE_EPISODES = 8


def env_runner_class():
    """RLlib's ``SingleAgentEnvRunner`` that records the env steps and wall seconds of
    every ``sample()`` call (``pop_sample_log``) and keeps the observations and rewards of
    the first :data:`PROBE_EPISODES` whole episodes it sampled (``pop_probe``)."""
    import numpy as np
    from ray.rllib.env.single_agent_env_runner import SingleAgentEnvRunner

    class TimedEnvRunner(SingleAgentEnvRunner):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            self.sample_log = []
            self.probe = []

        def sample(self, *args, **kwargs):
            t = time.perf_counter()
            episodes = super().sample(*args, **kwargs)
            self.sample_log.append((sum(len(e) for e in episodes), time.perf_counter() - t))
            for e in episodes:
                if len(self.probe) < PROBE_EPISODES and e.t_started == 0 and (e.is_terminated or e.is_truncated):
                    obs = np.asarray(e.get_observations(slice(0, len(e))), np.float32)
                    self.probe.append((obs, np.asarray(e.get_rewards(), np.float64), bool(e.is_terminated)))
            return episodes

        def pop_sample_log(self):
            log, self.sample_log = self.sample_log, []
            return log

        def pop_probe(self):
            probe, self.probe = self.probe, []
            return probe

    return TimedEnvRunner


def critic_snapshot(algo):
    """A copy of the learner's module as it is now (before an iteration's update), or
    ``None`` where the learner is not in this process."""
    import copy

    group = algo.learner_group
    if not group.is_local:
        return None
    return copy.deepcopy(group._learner.module["default_policy"]).eval()


def fresh_value_error(algo, critic, args) -> float:
    """The mean squared error of ``critic`` (a :func:`critic_snapshot` taken before this
    iteration) against the discounted returns the episodes sampled in this iteration
    actually got, over their first ``--fragment - 500`` steps (where the return's tail
    past the episode's end weighs at most gamma^500 = 0.007) or every step of an episode
    that terminated: how well the critic predicts returns on episodes it has not trained
    on, in the learner's reward units. RLlib's ``vf_loss`` is instead the loss of the
    iteration's last minibatch against the GAE targets, after the critic learned on them."""
    import numpy as np
    import torch

    group = algo.env_runner_group
    if critic is None:
        return math.nan
    if group.num_remote_env_runners() > 0:
        probes = [p for ps in group.foreach_env_runner(lambda w: w.pop_probe(), local_env_runner=False) for p in ps]
    else:
        probes = algo.env_runner.pop_probe()
    errors = []
    for obs, rewards, terminated in probes:
        g, returns = 0.0, np.empty(len(rewards))
        for t in range(len(rewards) - 1, -1, -1):
            g = rewards[t] + args.gamma * g
            returns[t] = g
        n = len(rewards) if terminated else max(0, len(rewards) - 500)
        if n == 0:
            continue
        with torch.no_grad():
            v = critic.compute_values({"obs": torch.from_numpy(obs[:n])}).numpy()
        errors.append((v - returns[:n]) ** 2)
    return float(np.concatenate(errors).mean()) if errors else math.nan


def reward_scale(args) -> float:
    """The factor on the reward the learner sees: ``--reward-scale``, default ``1 - gamma``."""
    return 1.0 - args.gamma if args.reward_scale is None else args.reward_scale


def build(args) -> "object":
    """The PPO algorithm of these settings."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec
    from ray.tune.registry import register_env

    register_env("excavator", make_env)
    env_config = {"endpoint": args.endpoint, "mode": "residual", "normalize": True, "last_action": True, "reward_scale": reward_scale(args)}
    if args.scenario:
        env_config["scenario"] = json.loads(args.scenario) if args.scenario.startswith(("{", "[")) else args.scenario
    runner_resources = {args.runner_resource: 1} if args.runner_resource else {}
    batch = max(1, args.env_runners) * args.envs_per_runner * args.fragment
    model_config = {
        "fcnet_hiddens": [128, 128], "vf_share_layers": False, "free_log_std": True,
        "log_std_init": math.log(args.initial_std), "vf_bias_init": args.vf_bias_init,
    }
    return (
        PPOConfig()
        .environment("excavator", env_config=env_config, normalize_actions=False, clip_actions=False)
        .env_runners(
            env_runner_cls=env_runner_class(),
            num_env_runners=args.env_runners,
            num_envs_per_env_runner=args.envs_per_runner,
            gym_env_vectorize_mode="vector_entry_point",
            rollout_fragment_length=args.fragment,
            num_cpus_per_env_runner=args.cpus_per_runner,
            custom_resources_per_env_runner=runner_resources,
        )
        .training(
            lr=args.lr, gamma=args.gamma, lambda_=args.gae_lambda, train_batch_size_per_learner=batch,
            minibatch_size=min(args.minibatch, batch), num_epochs=args.epochs, vf_clip_param=math.inf,
            vf_loss_coeff=1.0, entropy_coeff=0.0,
        )
        .rl_module(rl_module_spec=RLModuleSpec(module_class=module_class(), model_config=model_config))
        .debugging(seed=args.seed)
        .build_algo()
    )


def sampling(algo) -> tuple[int, float]:
    """Env steps sampled since the last call and the sampling seconds: the slowest
    runner's total ``sample()`` time (the runners sample in parallel)."""
    group = algo.env_runner_group
    if group.num_remote_env_runners() > 0:
        logs = group.foreach_env_runner(lambda w: w.pop_sample_log(), local_env_runner=False)
    else:
        logs = [algo.env_runner.pop_sample_log()]
    steps = sum(n for log in logs for n, _ in log)
    return steps, max(sum(s for _, s in log) for log in logs)


def summarize(algo, result: dict, args, critic=None) -> dict:
    """One iteration's figures (see the module docstring); ``critic``, the
    :func:`critic_snapshot` taken before the iteration, for its error on fresh episodes."""
    er, lr = result["env_runners"], result["learners"]["default_policy"]
    steps, seconds = sampling(algo)
    return {
        "vf_error_fresh": fresh_value_error(algo, critic, args),
        "vf_loss": float(lr["vf_loss"]),
        "vf_explained_var": float(lr.get("vf_explained_var", math.nan)),
        "episode_return_mean": float(er.get("episode_return_mean", math.nan)) / reward_scale(args),
        "episodes": int(er.get("num_episodes", 0)),
        "env_steps": steps,
        "sample_s": seconds,
        "env_steps_per_s_sampling": steps / seconds if seconds > 0 else math.nan,
    }


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--endpoint", default="tcp/127.0.0.1:7447")
    p.add_argument("--iterations", type=int, default=20)
    p.add_argument("--env-runners", type=int, default=2)
    p.add_argument("--envs-per-runner", type=int, default=128)
    p.add_argument("--fragment", type=int, default=900, help="rollout_fragment_length: steps per sub-environment and iteration")
    p.add_argument("--epochs", type=int, default=2)
    p.add_argument("--minibatch", type=int, default=8192)
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--gamma", type=float, default=0.99)
    p.add_argument("--gae-lambda", type=float, default=0.95)
    p.add_argument("--reward-scale", type=float, default=None, help="the reward's factor for the learner (default 1 - gamma: values in [0, 1])")
    p.add_argument("--initial-std", type=float, default=0.3, help="the Gaussian policy's initial std (the SB3 recipe's)")
    p.add_argument("--vf-bias-init", type=float, default=0.5, help="the value head's initial output (the middle of [0, 1])")
    p.add_argument("--seed", type=int, default=0, help="RLlib's seed (torch's initial weights, the episodes' seeds)")
    p.add_argument("--cpus-per-runner", type=float, default=1.0)
    p.add_argument("--runner-resource", default=None, help="a custom resource each env runner needs (one runner per node that has it)")
    p.add_argument("--scenario", default=None, help="a preset name or scenario JSON (default: the training scenarios)")
    p.add_argument("--ray-address", default=None, help="a running Ray cluster (e.g. auto); default: a local one")
    p.add_argument("--json", default=None, help="write one line per iteration (value loss, returns, episodes, steps/s) to this file")
    return p.parse_args(argv)


def main(argv=None) -> None:
    import ray

    args = parse_args(argv)
    ray.init(address=args.ray_address, include_dashboard=False, log_to_driver=False)
    algo = build(args)
    for i in range(args.iterations):
        t0 = time.time()
        critic = critic_snapshot(algo)
        row = {"iteration": i, **summarize(algo, algo.train(), args, critic), "iteration_s": time.time() - t0}
        print(json.dumps(row), flush=True)
        if args.json:
            with open(args.json, "a") as f:
                f.write(json.dumps(row) + "\n")
    algo.stop()
    ray.shutdown()


if __name__ == "__main__":
    main()
