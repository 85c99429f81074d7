"""A stable-baselines3 ``VecEnv`` over :class:`~excavator_gym.vector.ExcavatorVectorEnv`:
one batched request per step for all sub-environments (``pip install
'excavator-gym[sb3]'``).

    from excavator_gym.sb3 import ExcavatorSB3VecEnv
    from stable_baselines3 import PPO
    env = ExcavatorSB3VecEnv(64, endpoint="tcp/127.0.0.1:7447", scenario=TRAIN_SCENARIOS * 16)
    PPO("MlpPolicy", env).learn(1_000_000)

``step_async`` sends the actions of every sub-environment (the vector env's ``send``)
and returns at once; ``step_wait`` waits for them (its ``recv``), so whatever runs in
between overlaps the server's step.

SB3's autoreset contract: when a sub-environment's episode ends, ``step_wait`` returns the
first observation of its next episode, with the last one in
``infos[i]["terminal_observation"]``; ``infos[i]["TimeLimit.truncated"]`` is true when the
episode ended by time and not by failure (every step carries it, as ``DummyVecEnv``
does). The vector env resets those sub-environments within the same step
(``AutoresetMode.SAME_STEP``, one more request only on steps where an episode ends).
``seed(s)`` seeds the next ``reset`` (sub-environment ``i`` gets ``s + i``).

``get_attr``, ``set_attr`` and ``env_method`` act on per-sub-environment views with the
attributes ``scenario`` (settable; used from the next reset), ``mode``, ``spec``,
``render_mode``, ``observation_space``, ``action_space`` and the methods
``get_wrapper_attr(name)`` and ``set_scenario(scenario)``.
"""

from __future__ import annotations

from typing import Any, Iterable, Sequence

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from .vector import ExcavatorVectorEnv


class _SubEnv:
    """The view of one sub-environment that ``get_attr``/``env_method`` act on."""

    def __init__(self, venv: ExcavatorVectorEnv, i: int):
        self._venv, self._i = venv, i

    @property
    def render_mode(self):
        return self._venv.render_mode

    @property
    def scenario(self):
        return self._venv.scenarios[self._i]

    @scenario.setter
    def scenario(self, value):
        self._venv.scenarios[self._i] = value

    def set_scenario(self, scenario) -> None:
        """Uses ``scenario`` from the next reset on."""
        self.scenario = scenario

    @property
    def mode(self) -> str:
        return self._venv.mode

    @property
    def spec(self):
        return self._venv.spec

    @property
    def observation_space(self):
        return self._venv.single_observation_space

    @property
    def action_space(self):
        return self._venv.single_action_space

    def get_wrapper_attr(self, name: str) -> Any:
        return getattr(self, name)


class ExcavatorSB3VecEnv(VecEnv):
    """``num_envs`` excavator sessions as an SB3 ``VecEnv``.

    Arguments: ``num_envs``, then the keyword arguments of
    :class:`~excavator_gym.vector.ExcavatorVectorEnv` (``endpoint``, ``config``,
    ``server_id``, ``mode``, ``scenario``, ``timeout``, ``max_episode_steps``,
    ``render_mode``, ``normalize``, ``last_action``).
    """

    def __init__(self, num_envs: int, **kwargs: Any):
        kwargs.pop("autoreset_mode", None)
        # step_wait returns every sub-environment: one group of all of them.
        kwargs.pop("batch_size", None)
        self.venv = ExcavatorVectorEnv(num_envs, autoreset_mode=AutoresetMode.SAME_STEP, **kwargs)
        self._subs = [_SubEnv(self.venv, i) for i in range(self.venv.num_envs)]
        self._all = np.arange(self.venv.num_envs)
        super().__init__(self.venv.num_envs, self.venv.single_observation_space, self.venv.single_action_space)

    # -- VecEnv API ---------------------------------------------------------------------------

    def reset(self) -> np.ndarray:
        seeds = None
        if any(s is not None for s in self._seeds):
            draws = np.random.randint(0, 2**31 - 1, size=self.num_envs)
            seeds = [int(s) if s is not None else int(d) for s, d in zip(self._seeds, draws)]
        options = self._options[0] if self._options and self._options[0] else None
        obs, _ = self.venv.reset(seed=seeds, options=options)
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.send(actions, self._all)

    def step_wait(self):
        obs, rewards, terminated, truncated, info = self.venv.recv()
        dones = terminated | truncated
        verr, terms, cmd = info["vertical_error_m"], info["reward_terms"], info["command"]
        time_limit = truncated & ~terminated
        infos: list[dict] = [
            {"vertical_error_m": float(verr[i]), "reward_terms": terms[i], "command": cmd[i], "TimeLimit.truncated": bool(time_limit[i])}
            for i in range(self.num_envs)
        ]
        if dones.any():
            final = info.get("final_obs")
            why = info.get("termination")
            for i in np.flatnonzero(dones):
                if final is not None and final[i] is not None:
                    infos[i]["terminal_observation"] = final[i]
                if why is not None and why[i]:
                    infos[i]["termination"] = why[i]
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def _views(self, indices: VecEnvIndices) -> list[_SubEnv]:
        return [self._subs[i] for i in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(s, attr_name) for s in self._views(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for s in self._views(indices):
            setattr(s, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        return [getattr(s, method_name)(*method_args, **method_kwargs) for s in self._views(indices)]

    def env_is_wrapped(self, wrapper_class, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._views(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        """One frame per sub-environment with ``render_mode="rgb_array"`` (what SB3's
        ``VecEnv.render`` tiles and ``VecVideoRecorder`` records), else ``None`` each."""
        frames = self.venv.render()
        return list(frames) if frames is not None else [None for _ in range(self.num_envs)]

    def _get_indices(self, indices: VecEnvIndices) -> Iterable[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return indices
