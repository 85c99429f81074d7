"""Training and evaluating residual policies over the environments: the linear policy and
the policy loader (:mod:`~excavator_gym.rl.policy`), episode rollouts and the paper's
metrics (:mod:`~excavator_gym.rl.rollout`), the comparison with TDCSA-ISS
(:mod:`~excavator_gym.rl.compare`, ``excavator-compare``), the ARS trainer
(:mod:`~excavator_gym.rl.train_residual`, ``excavator-train-residual``), the
stable-baselines3 recipes (:mod:`~excavator_gym.rl.train_sb3`, ``excavator-train-sb3``)
and the end-to-end demo (:mod:`~excavator_gym.rl.demo`, ``excavator-demo``). Each command
also runs as ``python -m excavator_gym.rl.<module>``.

These build on the package's environments and never the other way round.
"""
