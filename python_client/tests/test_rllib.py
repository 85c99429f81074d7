"""RLlib for real (opt-in, `make test-rllib`: Ray and torch in .venv-rllib): the example
`examples/rl/rllib_ppo.py` with its defaults runs PPO for 10 iterations: every iteration
completes episodes, the critic's error on fresh episodes falls 3x, it explains most of its
targets' variance and improves, and the return and the env steps per second while
sampling are printed (not asserted: the return's rise is within its spread on the current
plant, and the rate is a timing); and on a Ray cluster on this machine (`ray.cluster_utils.Cluster`: a head and two
worker raylets, separate processes), each worker beside its own `excavator serve`, the env
runners land one per worker node, each reaches its own node's server, and training
iterations complete episodes."""

from __future__ import annotations

import importlib.util
import pathlib

import pytest

ray = pytest.importorskip("ray")
pytest.importorskip("torch")

from conftest import ServerProcess  # noqa: E402

EXAMPLE = pathlib.Path(__file__).resolve().parents[2] / "examples" / "rl" / "rllib_ppo.py"


def example():
    spec = importlib.util.spec_from_file_location("rllib_ppo", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def run(mod, argv, iterations):
    """The example's algorithm of ``argv`` trained for ``iterations``: its per-iteration
    figures (``summarize``) and, per env runner, the server ids its vector env used."""
    args = mod.parse_args(argv)
    algo = mod.build(args)
    rows = []
    try:
        for _ in range(iterations):
            critic = mod.critic_snapshot(algo)
            rows.append(mod.summarize(algo, algo.train(), args, critic))
            print(rows[-1], flush=True)
        servers = algo.env_runner_group.foreach_env_runner(lambda w: sorted({s.server_id for s in w.env.unwrapped.servers}), local_env_runner=False)
    finally:
        algo.stop()
    return rows, servers


def test_ppo_learns_its_values_and_every_iteration_completes_episodes():
    mod = example()
    s = ServerProcess().start()
    try:
        ray.init(num_cpus=3, include_dashboard=False, log_to_driver=False)
        # The example's defaults: 2 runners x 128 sessions on the training scenarios,
        # fragments of one 900-step episode (230,400 steps an iteration).
        rows, servers = run(mod, ["--endpoint", s.endpoint], 10)
    finally:
        ray.shutdown()
        s.stop()
    rate = sum(r["env_steps"] for r in rows) / sum(r["sample_s"] for r in rows)
    print(f"env steps/s while sampling: {rate:,.0f} (per iteration: {[round(r['env_steps_per_s_sampling']) for r in rows]})")
    print(f"critic's error on fresh episodes {[round(r['vf_error_fresh'], 6) for r in rows]}")
    print(f"value loss {[round(r['vf_loss'], 6) for r in rows]}, explained variance {[round(r['vf_explained_var'], 3) for r in rows]}")
    print(f"mean return {[round(r['episode_return_mean'], 1) for r in rows]}")
    # A fragment is one episode, so every sub-environment completes one in every iteration
    # (an early termination adds one).
    assert all(r["episodes"] >= 256 for r in rows), rows
    # The value loss that the issue asks to fall 3x, measured where it means something:
    # the critic's squared error against the discounted returns that episodes it has not
    # trained on actually got (`fresh_value_error`: the critic as it was before each
    # iteration, on that iteration's episodes), the initial critic's in iteration 1 and the
    # critic after 9 iterations' in iteration 10. Measured at 661d763 (seed 0): 2.77e-2 in
    # iteration 1, 5.43e-3 in iteration 10 (5.1x).
    fresh = [r["vf_error_fresh"] for r in rows]
    assert fresh[-1] < fresh[0] / 3, fresh
    # The critic explains much of its targets' variance from the first iteration on (values
    # in [0, 1], the head starting at 0.5) and keeps improving: 0.63 in iteration 1, 0.84 in
    # iteration 10 at 661d763. RLlib's own `vf_loss` does not fall 3x, nor reliably at all
    # (1.15e-3 and 1.02e-3 at 661d763): it is the loss of an iteration's last minibatch, so
    # the first iteration's is already that of a critic fitted within it, and its
    # lambda-return targets, built from the critic, spread as it learns (see
    # docs/python.md).
    ev = [r["vf_explained_var"] for r in rows]
    assert all(e > 0.3 for e in ev) and ev[-1] > 0.7 and ev[-1] > ev[0], ev
    # The return is printed, not asserted: on the current plant (the class's hysteresis on,
    # the retuned baselines) it went from 376.9 in iteration 1 to a mean of 384.4 over the
    # last three at 661d763, a rise of 7.5 against a spread of about 7 for a mean over 256
    # episodes; the earlier plant's rise of 21-49 no longer holds in 10 iterations.
    assert servers == [[s.server_id], [s.server_id]]


def test_two_ray_nodes_each_beside_its_own_server():
    from ray.cluster_utils import Cluster

    mod = example()
    a, b = ServerProcess().start(), ServerProcess().start()
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
    try:
        # Two worker nodes, each with the custom resource one runner needs and the
        # endpoint of the server beside it in its raylet's environment (inherited by the
        # runners it starts), as `EXCAVATOR_ENDPOINT=... ray start --resources ...` does.
        for srv in (a, b):
            cluster.add_node(num_cpus=1, resources={"excavator_server": 1}, env_vars={"EXCAVATOR_ENDPOINT": srv.endpoint})
        cluster.wait_for_nodes()
        ray.init(address=cluster.address, log_to_driver=False)
        scenario = '{"preset": "free-0", "line": {"duration_s": 1.0, "length_m": 0.5, "ramp_s": 0.3}, "settle_s": 0.2}'
        argv = ["--endpoint", "tcp/127.0.0.1:1", "--env-runners", "2", "--envs-per-runner", "4", "--fragment", "120",
                "--epochs", "2", "--runner-resource", "excavator_server", "--scenario", scenario]
        rows, servers = run(mod, argv, 2)
    finally:
        ray.shutdown()
        cluster.shutdown()
        a.stop()
        b.stop()
    # One runner per node, each on its own node's server (the driver's --endpoint is a
    # dead port: a runner that fell back to it would have failed).
    assert sorted(servers) == sorted([[a.server_id], [b.server_id]]), servers
    assert all(r["episodes"] > 0 for r in rows), rows
