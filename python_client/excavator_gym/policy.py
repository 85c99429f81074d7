"""Residual policies: the linear policy that ``train_residual`` saves, and loading a policy
given as a file or as ``module:callable``.

A policy is any callable that maps a batch of observations, a ``(N, 37)`` float32 array,
to a batch of residual actions, a ``(N, 3)`` array in [-1, 1] (a single ``(37,)``
observation gives a ``(3,)`` action).
"""

from __future__ import annotations

import importlib
import importlib.util
import json
from pathlib import Path
from typing import Callable

import numpy as np

Policy = Callable[[np.ndarray], np.ndarray]


PROGRESS_INDEX = 35  # observation element ``progress`` (t / motion duration, clipped to [0, 1])


def phase_features(progress: np.ndarray, n: int) -> np.ndarray:
    """``n`` Gaussian bumps of the motion's progress (centres evenly spaced on [0, 1], width
    the spacing) and a constant 1: ``(..., n + 1)``. With them a linear policy can learn a
    feed-forward correction that depends on the phase of the stroke (the start transient,
    the stop), which a linear map of the other observations cannot express. ``n = 0``
    gives no columns."""
    p = np.asarray(progress, dtype=np.float64)[..., None]
    if n <= 0:
        return np.zeros(p.shape[:-1] + (0,))
    c = np.linspace(0.0, 1.0, n)
    w = 1.0 / (n - 1) if n > 1 else 1.0
    return np.concatenate([np.exp(-0.5 * ((p - c) / w) ** 2), np.ones_like(p)], axis=-1)


def raw_features(obs: np.ndarray, phase_basis: int) -> np.ndarray:
    """The observations followed by ``phase_basis`` Gaussian bumps of their progress
    element (:func:`phase_features` without its constant)."""
    obs = np.asarray(obs, dtype=np.float64)
    if phase_basis <= 0:
        return obs
    return np.concatenate([obs, phase_features(obs[..., PROGRESS_INDEX], phase_basis)[..., :-1]], axis=-1)


class LinearPolicy:
    """``a = clip(W [(f(obs) - mean) / std, 1], -1, 1)``: linear over normalised inputs (the
    policy class of augmented random search, Mania et al. 2018). ``f(obs)`` is the
    observation itself, or with ``phase_basis > 0`` the observation followed by that many
    Gaussian bumps of the stroke's progress (:func:`raw_features`), normalised like the
    observations (a bump is on for a small part of the episode, so unnormalised its weights
    would be explored far less than the others), and then a constant 1.

    Attributes:
        W: ``(3, obs_dim)`` weights; ``(3, obs_dim + phase_basis + 1)`` with a phase basis.
        mean, std: input normalisation, ``(obs_dim + phase_basis,)`` each.
        phase_basis: number of progress bumps (0: none, and no bias column).
        meta: what it was trained on (JSON-serialisable).
    """

    def __init__(self, W: np.ndarray, mean: np.ndarray, std: np.ndarray, meta: dict | None = None, phase_basis: int = 0):
        self.W = np.asarray(W, dtype=np.float64)
        self.mean = np.asarray(mean, dtype=np.float64)
        self.std = np.asarray(std, dtype=np.float64)
        self.phase_basis = int(phase_basis)
        self.meta = dict(meta or {})
        want = self.mean.size + (1 if self.phase_basis > 0 else 0)
        if self.W.ndim != 2 or self.W.shape[1] != want or self.std.shape != self.mean.shape:
            raise ValueError(f"W has shape {self.W.shape}, mean {self.mean.shape}, std {self.std.shape}: expected (act_dim, {want}) with a phase basis of {self.phase_basis}")

    @classmethod
    def zero(cls, obs_dim: int = 37, act_dim: int = 3) -> "LinearPolicy":
        """The zero residual: exactly the TDCSA-ISS baseline."""
        return cls(np.zeros((act_dim, obs_dim)), np.zeros(obs_dim), np.ones(obs_dim))

    @property
    def obs_dim(self) -> int:
        return self.mean.size - self.phase_basis

    def features(self, obs: np.ndarray) -> np.ndarray:
        """What ``W`` multiplies: the normalised inputs, then (with a phase basis) a 1."""
        x = (raw_features(obs, self.phase_basis) - self.mean) / self.std
        if self.phase_basis > 0:
            x = np.concatenate([x, np.ones(x.shape[:-1] + (1,))], axis=-1)
        return x

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return np.clip(self.features(obs) @ self.W.T, -1.0, 1.0).astype(np.float32)

    def save(self, path: str | Path) -> None:
        np.savez(path, W=self.W, mean=self.mean, std=self.std, phase_basis=np.array(self.phase_basis), meta=np.array(json.dumps(self.meta)))

    @classmethod
    def load(cls, path: str | Path) -> "LinearPolicy":
        with np.load(path, allow_pickle=False) as f:
            nb = int(f["phase_basis"]) if "phase_basis" in f.files else 0
            return cls(f["W"], f["mean"], f["std"], json.loads(str(f["meta"])), phase_basis=nb)


class SB3Policy:
    """A stable-baselines3 model saved by ``excavator_gym.train_sb3`` (``.zip``), used
    deterministically (the mean action). Needs the ``[sb3]`` extra."""

    def __init__(self, path: str | Path):
        from stable_baselines3 import PPO, SAC

        last = None
        for cls in (PPO, SAC):
            try:
                self.model = cls.load(str(path), device="cpu")
                break
            except Exception as e:  # the wrong algorithm's loader fails on the parameters
                last = e
        else:
            raise ValueError(f"{path}: not a PPO or SAC model ({last})")

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        a, _ = self.model.predict(np.asarray(obs, dtype=np.float32), deterministic=True)
        return np.clip(a, -1.0, 1.0).astype(np.float32)


def load_policy(spec: str) -> Policy:
    """A policy from ``spec``: a ``.npz`` file saved by ``train_residual``, a ``.zip``
    saved by ``train_sb3`` (needs stable-baselines3), or ``MODULE:CALLABLE`` /
    ``path/to/file.py:CALLABLE`` (the callable is the policy; if it is a class or a
    factory taking no arguments, call it once yourself and expose the instance)."""
    if spec == "zero":
        return LinearPolicy.zero()
    if spec.endswith(".zip"):
        if not Path(spec).exists():
            raise FileNotFoundError(f"policy file {spec} not found")
        return SB3Policy(spec)
    if ":" not in spec or spec.endswith(".npz"):
        p = Path(spec)
        if not p.exists():
            raise FileNotFoundError(f"policy file {spec} not found (expected a .npz from train_residual or MODULE:CALLABLE)")
        return LinearPolicy.load(p)
    mod_name, attr = spec.rsplit(":", 1)
    if mod_name.endswith(".py"):
        path = Path(mod_name)
        if not path.exists():
            raise FileNotFoundError(f"policy module file {mod_name} not found")
        s = importlib.util.spec_from_file_location(path.stem, path)
        mod = importlib.util.module_from_spec(s)
        s.loader.exec_module(mod)
    else:
        mod = importlib.import_module(mod_name)
    try:
        fn = getattr(mod, attr)
    except AttributeError:
        raise AttributeError(f"{mod_name} has no attribute {attr!r}") from None
    if not callable(fn):
        raise TypeError(f"{spec} is not callable")
    return fn
