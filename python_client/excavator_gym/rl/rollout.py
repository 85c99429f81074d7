"""One episode per sub-environment of a vector env, and the paper's metrics of each."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from ..vector import ExcavatorVectorEnv


@dataclass
class Episode:
    """The trace of one episode."""

    vertical_error_m: np.ndarray  # (T,)
    joint_error_rad: np.ndarray  # (T, 3)
    command: np.ndarray  # (T, 3)
    reward: np.ndarray  # (T,)
    terminated: bool

    def metrics(self) -> dict:
        """Max, RMS and mean vertical error (cm), max and RMS joint errors (deg, boom, arm,
        bucket), effort (time mean of the squared command per valve), as `excavator eval`
        computes them."""
        e = self.vertical_error_m * 100.0
        j = np.degrees(self.joint_error_rad)
        return {
            "max_abs_vertical_error_cm": float(np.abs(e).max()),
            "rms_vertical_error_cm": float(np.sqrt(np.mean(e**2))),
            "mean_vertical_error_cm": float(e.mean()),
            "max_abs_joint_error_deg": np.abs(j).max(axis=0).tolist(),
            "rms_joint_error_deg": np.sqrt(np.mean(j**2, axis=0)).tolist(),
            "effort": np.mean(self.command**2, axis=0).tolist(),
            "return": float(self.reward.sum()),
            "steps": int(len(e)),
            "terminated": bool(self.terminated),
        }


def episode_cost(rms: np.ndarray, terminated: np.ndarray, base_rms: np.ndarray | None, base_terminated: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Mean per-episode cost: the policy's RMS vertical error divided by the baseline's on
    the same scenario and seed (``base_rms``; every scenario and seed counts equally, however
    large its own error), or the RMS in cm when ``base_rms`` is None. A terminated episode
    adds 10. Episodes on which the baseline terminated (``base_terminated``: a parameter
    draw TDCSA-ISS cannot track, so no ratio to improve) are left out of the ratio's mean."""
    cost = (rms / np.maximum(base_rms, 1e-3) if base_rms is not None else rms) + 10.0 * terminated
    keep = np.ones(cost.shape, dtype=bool) if base_terminated is None or base_rms is None else ~np.asarray(base_terminated, dtype=bool)
    if not keep.any():
        keep[:] = True
    return cost, keep


def run_episodes(venv: ExcavatorVectorEnv, act: Callable[[np.ndarray], np.ndarray], seeds: Sequence[int], progress: Callable[[int], None] | None = None) -> list[Episode]:
    """Resets ``venv`` with ``seeds`` (one per sub-environment) and steps it until every
    sub-environment has finished its episode; ``act`` maps the ``(N, D)`` observations
    (``D`` the length of ``venv``'s single observation space, ``OBS_DIM`` for a default
    server's) to ``(N, 3)`` actions. Sub-environments that have finished get zero actions
    (their autoreset steps are not recorded)."""
    n = venv.num_envs
    obs, _ = venv.reset(seed=list(seeds))
    done = np.zeros(n, dtype=bool)
    length = np.zeros(n, dtype=int)
    term = np.zeros(n, dtype=bool)
    verr, jerr, cmd, rew = [], [], [], []
    k = 0
    while not done.all():
        a = np.asarray(act(obs), dtype=np.float32).reshape(n, 3)
        a[done] = 0.0
        obs, r, te, tr, info = venv.step(a)
        live = ~done
        length[live] += 1
        verr.append(info["vertical_error_m"].copy())
        jerr.append(info["joint_error_rad"].copy())
        cmd.append(info["command"].copy())
        rew.append(r.copy())
        term |= te & live
        done |= (te | tr) & live
        k += 1
        if progress is not None:
            progress(k)
    V, J, C, R = np.array(verr), np.array(jerr), np.array(cmd), np.array(rew)
    return [Episode(V[: length[i], i], J[: length[i], i], C[: length[i], i], R[: length[i], i], bool(term[i])) for i in range(n)]
