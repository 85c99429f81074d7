"""Residual policies: the linear policy that ``train_residual`` saves, and loading a policy
given as a file or as ``module:callable``.

A policy is any callable that maps a batch of observations, a ``(N, OBS_DIM)`` float32
array, to a batch of residual actions, a ``(N, 3)`` array in [-1, 1] (a single
``(OBS_DIM,)`` observation gives a ``(3,)`` action). :data:`OBS_DIM` is the length of a
default server's observation
(:data:`~excavator_gym.transport.observation_layout.OBSERVATION`).
"""

from __future__ import annotations

import importlib
import importlib.util
import json
from pathlib import Path
from typing import Callable

import numpy as np

from ..transport.observation_layout import OBSERVATION

Policy = Callable[[np.ndarray], np.ndarray]

#: The names of a default server's observation elements, in order, and their number.
OBSERVATION_NAMES = tuple(f[0] for f in OBSERVATION)
OBS_DIM = len(OBSERVATION_NAMES)


PROGRESS_INDEX = OBSERVATION_NAMES.index("progress")  # t / motion duration, clipped to [0, 1]
LD_INDEX = OBSERVATION_NAMES.index("ld_boom")  # ``ld_boom``, ``ld_arm``, ``ld_bucket`` (reference piston velocities, m/s)
if OBSERVATION_NAMES[LD_INDEX:LD_INDEX + 3] != ("ld_boom", "ld_arm", "ld_bucket"):
    raise ImportError("the observation layout no longer has ld_boom, ld_arm, ld_bucket in a row")

#: Values derived from the observation that ``phase_products`` may name, after the
#: observation's own (index ``obs_dim + k``): the direction of the reference piston
#: velocities, ``ld / sqrt(|ld|^2 + LD_SCALE^2)``. It says which way the line runs (the boom
#: element goes from +0.37 on a -30 deg line to +0.09 on a +30 deg one at an eighth of the
#: stroke) whatever the speed, and fades to 0 at rest.
DERIVED = ("ld_dir_boom", "ld_dir_arm", "ld_dir_bucket")
LD_SCALE = 0.02  # m/s: below about this reference speed the direction fades out


def derived_features(obs: np.ndarray) -> np.ndarray:
    """The :data:`DERIVED` values of a batch of observations, ``(..., 3)``."""
    ld = np.asarray(obs, dtype=np.float64)[..., LD_INDEX:LD_INDEX + 3]
    return ld / np.sqrt((ld**2).sum(axis=-1, keepdims=True) + LD_SCALE**2)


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


def input_dim(obs_dim: int, phase_basis: int, n_products: int = 0, n_highpass: int = 0) -> int:
    """Length of a :class:`LinearPolicy`'s inputs before the bias: the observation, the
    bumps, the bumps' products and the high-passed observations."""
    return obs_dim + max(phase_basis, 0) * (1 + n_products) + n_highpass


def raw_features(obs: np.ndarray, phase_basis: int, products: tuple[int, ...] | list[int] = ()) -> np.ndarray:
    """The observations followed by ``phase_basis`` Gaussian bumps of their progress
    element (:func:`phase_features` without its constant), then each bump times each of
    the observations ``products`` (indices; bump-major; ``obs_dim + k`` is the k-th of
    :data:`DERIVED`): with them the feed-forward of a phase can depend on what the
    observation says of the line, e.g. the direction of the reference piston velocities,
    which changes with the line's incline."""
    obs = np.asarray(obs, dtype=np.float64)
    if phase_basis <= 0:
        return obs
    bumps = phase_features(obs[..., PROGRESS_INDEX], phase_basis)[..., :-1]
    parts = [obs, bumps]
    if len(products):
        ext = np.concatenate([obs, derived_features(obs)], axis=-1) if max(products) >= obs.shape[-1] else obs
        x = ext[..., list(products)]
        parts.append((bumps[..., :, None] * x[..., None, :]).reshape(obs.shape[:-1] + (phase_basis * len(products),)))
    return np.concatenate(parts, axis=-1)


class HighPass:
    """The observations ``indices`` minus their exponential moving average with time
    constant ``tau_s`` (one update per control period ``dt_s``): what oscillates in them,
    without the level, which differs from one line, load or soil to the next (a pressure's
    level is the load's; its swing is the oscillation a damping feedback needs). Stateful
    per row of the batch: a row restarts (output 0) when its progress is 0, the first
    observation of an episode, or when the batch size changes."""

    def __init__(self, indices: tuple[int, ...] | list[int], tau_s: float, dt_s: float = 0.01):
        self.indices = list(indices)
        self.alpha = min(1.0, dt_s / tau_s)
        self.ema: np.ndarray | None = None

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        flat = obs.reshape(-1, obs.shape[-1])
        x = flat[:, self.indices]
        if self.ema is None or self.ema.shape != x.shape:
            self.ema = x.copy()
        start = flat[:, PROGRESS_INDEX] == 0.0
        self.ema[start] = x[start]
        out = x - self.ema
        self.ema += self.alpha * out
        return out.reshape(obs.shape[:-1] + (len(self.indices),))


class LinearPolicy:
    """``a = clip(W [(f(obs) - mean) / std, 1], -1, 1)``: linear over normalised inputs (the
    policy class of augmented random search, Mania et al. 2018). ``f(obs)`` is the
    observation itself, or with ``phase_basis > 0`` the observation followed by that many
    Gaussian bumps of the stroke's progress and the bumps' products with the observations
    ``phase_products`` (:func:`raw_features`), normalised like the observations (a bump is
    on for a small part of the episode, so unnormalised its weights would be explored far
    less than the others), then (``highpass``) observations less their moving average
    (:class:`HighPass`, which makes the policy stateful: one instance per batch of
    episodes stepped together), and then a constant 1.

    Attributes:
        W: ``(3, d)`` weights, ``d`` = :func:`input_dim` (plus 1, the bias, with a phase
            basis).
        mean, std: input normalisation, ``(input_dim,)`` each.
        phase_basis: number of progress bumps (0: none, and no bias column).
        phase_products: observation indices multiplied by each bump (empty: none).
        highpass, highpass_tau_s: observation indices fed through a :class:`HighPass`, and
            its time constant (s).
        meta: what it was trained on (JSON-serialisable).
    """

    def __init__(self, W: np.ndarray, mean: np.ndarray, std: np.ndarray, meta: dict | None = None, phase_basis: int = 0, phase_products: tuple[int, ...] | list[int] = (),
                 highpass: tuple[int, ...] | list[int] = (), highpass_tau_s: float = 0.5):
        self.W = np.asarray(W, dtype=np.float64)
        self.mean = np.asarray(mean, dtype=np.float64)
        self.std = np.asarray(std, dtype=np.float64)
        self.phase_basis = int(phase_basis)
        self.phase_products = tuple(int(i) for i in phase_products)
        if self.phase_products and self.phase_basis <= 0:
            raise ValueError("phase_products need a phase basis")
        self.highpass = tuple(int(i) for i in highpass)
        self.highpass_tau_s = float(highpass_tau_s)
        if self.highpass and not (self.highpass_tau_s > 0.0):
            raise ValueError(f"highpass_tau_s = {highpass_tau_s} must be > 0")
        self._hp = HighPass(self.highpass, self.highpass_tau_s) if self.highpass else None
        self.meta = dict(meta or {})
        want = self.mean.size + (1 if self.phase_basis > 0 else 0)
        if self.W.ndim != 2 or self.W.shape[1] != want or self.std.shape != self.mean.shape:
            raise ValueError(f"W has shape {self.W.shape}, mean {self.mean.shape}, std {self.std.shape}: expected (act_dim, {want}) with a phase basis of {self.phase_basis}")

    @classmethod
    def zero(cls, obs_dim: int = OBS_DIM, act_dim: int = 3) -> "LinearPolicy":
        """The zero residual: exactly the TDCSA-ISS baseline."""
        return cls(np.zeros((act_dim, obs_dim)), np.zeros(obs_dim), np.ones(obs_dim))

    @property
    def obs_dim(self) -> int:
        return self.mean.size - input_dim(0, self.phase_basis, len(self.phase_products), len(self.highpass))

    def raw(self, obs: np.ndarray) -> np.ndarray:
        """The inputs before normalisation (advances the high-pass state)."""
        r = raw_features(obs, self.phase_basis, self.phase_products)
        if self._hp is not None:
            r = np.concatenate([r, self._hp(obs)], axis=-1)
        return r

    def normalised(self, raw: np.ndarray) -> np.ndarray:
        """What ``W`` multiplies, from :meth:`raw`'s inputs: normalised, then (with a phase
        basis) a 1."""
        x = (raw - self.mean) / self.std
        if self.phase_basis > 0:
            x = np.concatenate([x, np.ones(x.shape[:-1] + (1,))], axis=-1)
        return x

    def features(self, obs: np.ndarray) -> np.ndarray:
        """What ``W`` multiplies: the normalised inputs, then (with a phase basis) a 1."""
        return self.normalised(self.raw(obs))

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return np.clip(self.features(obs) @ self.W.T, -1.0, 1.0).astype(np.float32)

    def save(self, path: str | Path) -> None:
        np.savez(path, W=self.W, mean=self.mean, std=self.std, phase_basis=np.array(self.phase_basis),
                 phase_products=np.array(self.phase_products, dtype=np.int64), highpass=np.array(self.highpass, dtype=np.int64),
                 highpass_tau_s=np.array(self.highpass_tau_s), meta=np.array(json.dumps(self.meta)))

    @classmethod
    def load(cls, path: str | Path) -> "LinearPolicy":
        with np.load(path, allow_pickle=False) as f:
            nb = int(f["phase_basis"]) if "phase_basis" in f.files else 0
            prod = [int(i) for i in f["phase_products"]] if "phase_products" in f.files else []
            hp = [int(i) for i in f["highpass"]] if "highpass" in f.files else []
            tau = float(f["highpass_tau_s"]) if "highpass_tau_s" in f.files else 0.5
            return cls(f["W"], f["mean"], f["std"], json.loads(str(f["meta"])), phase_basis=nb, phase_products=prod, highpass=hp, highpass_tau_s=tau)


class SB3Policy:
    """A stable-baselines3 model saved by ``excavator-train-sb3`` (``.zip``), used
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

        # What train_sb3 trained with (``<path>.json``): the client's observation options,
        # applied here to the server's observations (compare and rollouts pass those).
        meta = Path(str(path) + ".json")
        self.obs_options = json.loads(meta.read_text()).get("observation", {}) if meta.exists() else {}
        self._last: np.ndarray | None = None

    def _observe(self, obs: np.ndarray) -> np.ndarray:
        o = self.obs_options
        x = np.asarray(obs, dtype=np.float64)
        if not o or (not o.get("normalize") and not o.get("last_action")):
            return x.astype(np.float32)
        if o.get("last_action"):
            if self._last is None or self._last.shape[0] != x.shape[0]:
                self._last = np.zeros((x.shape[0], 3))
            # A row whose progress is 0 started an episode: no previous action.
            self._last[x[:, PROGRESS_INDEX] == 0.0] = 0.0
            x = np.concatenate([x, self._last], axis=1)
        x = (x - np.asarray(o["centre"])) / np.asarray(o["scale"])
        space = self.model.observation_space
        return np.clip(x.astype(np.float32), space.low, space.high)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.atleast_2d(np.asarray(obs))
        a, _ = self.model.predict(self._observe(obs), deterministic=True)
        a = np.clip(a, -1.0, 1.0).astype(np.float32)
        if self.obs_options.get("last_action"):
            self._last = np.asarray(a, dtype=np.float64).reshape(len(obs), 3).copy()
        return a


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
