"""The spaces a server declares, and the one check of an action before it is sent.

The observation and action spaces come from the server's spec (``Spec.observation`` and
``Spec.action`` name each element, its unit and its bounds). :func:`check_action` is the
client's only validation of actions, for the single env (one action) and the vector env
(one row per sub-environment) alike; the server validates again on its side.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from .errors import ActionOutOfRange, InvalidAction, NonFiniteAction

#: The action modes: ``"direct"`` valve commands, or ``"residual"`` corrections of the
#: TDCSA-ISS baseline's reference.
MODES = ("direct", "residual")

#: The ``ActionMode`` variant of each mode on the wire.
WIRE_MODE = {"direct": "Direct", "residual": "Residual"}

#: Order of ``info["reward_terms"]``: the costs that the reward subtracts from 1.
REWARD_TERMS = ("vertical", "joint", "command_rate")


def check_mode(mode: str) -> str:
    """``mode`` if it is one of :data:`MODES`; else ``ValueError``."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    return mode


def _box(fields) -> spaces.Box:
    lo = np.array([f.low for f in fields], dtype=np.float32)
    hi = np.array([f.high for f in fields], dtype=np.float32)
    return spaces.Box(lo, hi, dtype=np.float32)


def observation_space(spec) -> spaces.Box:
    """The observation space declared by a server's spec (float32)."""
    return _box(spec.observation)


def action_space(spec) -> spaces.Box:
    """The normalised action space declared by a server's spec (float32, [-1, 1])."""
    return _box(spec.action)


def to_obs(x: np.ndarray) -> np.ndarray:
    """float32 observations. The server clips them into the spec's bounds in float64, and
    rounding to float32 is monotonic, so they stay within the space's float32 bounds."""
    return np.asarray(x, dtype=np.float32)


def check_action(action: Any, space: spaces.Box, live: np.ndarray | None = None) -> np.ndarray:
    """The action as float64 values, checked against ``space`` before anything is sent.

    ``space`` is the single action space (shape ``(3,)``) or, with ``live`` (a boolean
    mask, one per row), the batched one (shape ``(N, 3)``): rows where ``live`` is false
    are not checked for their values (their actions are ignored: those sub-environments
    reset). Raises :class:`~excavator_gym.errors.InvalidAction` for a wrong shape or
    non-numbers, :class:`~excavator_gym.errors.NonFiniteAction` for NaN or infinity and
    :class:`~excavator_gym.errors.ActionOutOfRange` for a value outside the space's
    bounds (the first such element; non-finite ones are reported first); a message of a
    batch names the sub-environment.
    """
    shape = space.shape
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InvalidAction(f"action must be {shape[-1]} numbers, got {action!r}: {e}") from None
    if a.shape != shape:
        what = "actions" if live is not None else "action"
        raise InvalidAction(f"{what} must have shape {shape}, got shape {a.shape}")
    low, high = space.low, space.high
    if live is None and a.ndim == 1:
        # One action: three Python comparisons are faster than numpy's small-array calls.
        if all(lo <= v <= hi for v, lo, hi in zip(a.tolist(), low.tolist(), high.tolist())):
            return a
    bad = ~((a >= low) & (a <= high))  # NaN compares false: bad
    if live is not None:
        bad &= live[:, None]
    if not bad.any():
        return a
    nonfinite = bad & ~np.isfinite(a)
    first = tuple(int(i) for i in np.argwhere(nonfinite if nonfinite.any() else bad)[0])
    where = f"sub-environment {first[0]}: " if live is not None else ""
    v = a[first]
    if nonfinite.any():
        raise NonFiniteAction(f"{where}action element {first[-1]} is {v} (must be finite)")
    raise ActionOutOfRange(f"{where}action element {first[-1]} = {v} is outside [{low[first]:g}, {high[first]:g}]")
