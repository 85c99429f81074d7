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
from .transport.observation_layout import JOINT_RANGES_RAD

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


# -- What the client adds to the server's observation ---------------------------------------

def _joint_entry(link: str) -> tuple[str, float, float, str]:
    """The :data:`NORMALIZATION` entry of a joint angle: the middle and half of the joint's
    range over its cylinder's stroke, the default plant's as the server computes it
    (:data:`~excavator_gym.transport.observation_layout.JOINT_RANGES_RAD`, generated), to
    0.01 rad (so that a refit of the geometry that moves a range by less leaves trained
    policies' inputs as they were)."""
    lo, hi = JOINT_RANGES_RAD[link]
    why = f"rad: the middle and half of the {link}'s joint range over its stroke ({lo:.2f}..{hi:.2f})"
    return (f"q_{link}", round((lo + hi) / 2, 2), round((hi - lo) / 2, 2), why)


#: The scale of each observation element for ``normalize=True``: ``(name prefix, centre,
#: scale, why)``; the normalised value is ``(x - centre) / scale``, so that the values of
#: a TDCSA-ISS episode lie within about +/-4 while the bounds stay the physical ones (also
#: transformed). Normalising by the bounds instead squashes the errors to zero: the
#: bounds are what the physics allows (a whole stroke), the errors a few millimetres.
#: The first matching prefix applies; elements of no entry are left as they are. The joint
#: angles' entries come from the default plant's joint ranges (:func:`_joint_entry`).
NORMALIZATION: tuple[tuple[str, float, float, str], ...] = (
    *(_joint_entry(link) for link in JOINT_RANGES_RAD),
    ("qd_", 0.0, 0.5, "rad/s: the 0.5 m/s tip speed of the task turns the joints by up to ~0.5 rad/s"),
    ("e_l_", 0.0, 1.0, "cm: TDCSA-ISS tracks the pistons within about 1 cm"),
    ("int_e_l_", 0.0, 1.0, "cm s: the integral of a 1 cm error over 1 s"),
    ("preview", 0.0, 2.0, "cm: 100 ms of reference motion at the line's 0.2 m/s piston rates"),
    ("ld_", 0.0, 0.1, "m/s: the reference piston velocities peak at 0.1-0.2 m/s"),
    ("p_", 1.0, 1.0, "10 MPa: the working pressures, 0-35 MPa"),
    ("progress", 0.5, 0.5, "1: 0..1 to -1..1"),
    ("vertical_error", 0.0, 1.0, "cm: the task's sub-centimetre tracking"),
    ("base_pitch_rate", 0.0, 1.0, "mrad/s: the base rocks at a fraction of a mrad/s on the paper's lines"),
    ("base_pitch", 0.0, 0.2, "mrad: the base pitches up to about 0.15 mrad (0.009 deg) on the paper's grid"),
)

#: Names of the last-action entries that ``last_action=True`` appends, by mode.
LAST_ACTION_NAMES = {
    "residual": ("a_prev_normal", "a_prev_tangent", "a_prev_attack"),
    "direct": ("a_prev_boom", "a_prev_arm", "a_prev_bucket"),
}


class ObservationMap:
    """The observation the client returns, built from the server's: optionally the last
    action appended (``last_action``: three entries of the previous ``step``'s action, zero
    after a reset, named :data:`LAST_ACTION_NAMES`) and optionally normalised
    (``normalize``: :data:`NORMALIZATION`). ``layout`` is the result's
    ``(name, unit, low, high)`` per element, the server's spec (``Spec.observation``)
    followed by what the client added, and ``space`` its ``Box``. With neither option the
    observation is the server's, unchanged."""

    def __init__(self, spec, mode: str = "residual", normalize: bool = False, last_action: bool = False):
        self.normalize, self.last_action = bool(normalize), bool(last_action)
        fields = [(f.name, f.unit, float(f.low), float(f.high)) for f in spec.observation]
        if self.last_action:
            act = list(spec.action)
            unit = "1 (the previous step's action; 0 after a reset)"
            fields += [(n, unit, float(a.low), float(a.high)) for n, a in zip(LAST_ACTION_NAMES[mode], act)]
        centre = np.zeros(len(fields))
        scale = np.ones(len(fields))
        if self.normalize:
            for i, (name, _, _, _) in enumerate(fields):
                for prefix, c, s, _ in NORMALIZATION:
                    if name.startswith(prefix):
                        centre[i], scale[i] = c, s
                        break
            fields = [(n, f"({u} - {c:g}) / {s:g}", (lo - c) / s, (hi - c) / s) for (n, u, lo, hi), c, s in zip(fields, centre, scale)]
        self.layout: list[tuple[str, str, float, float]] = fields
        self.names: tuple[str, ...] = tuple(f[0] for f in fields)
        #: Per element: the normalised value is ``(x - centre) / scale`` (0 and 1 without
        #: ``normalize``).
        self.centre, self.scale = centre, scale
        lo = np.array([f[2] for f in fields], dtype=np.float32)
        hi = np.array([f[3] for f in fields], dtype=np.float32)
        self.space = spaces.Box(lo, hi, dtype=np.float32)
        self.identity = not (self.normalize or self.last_action)

    def __call__(self, obs: np.ndarray, last_action: np.ndarray | None = None) -> np.ndarray:
        """float32 observations (one ``(D,)`` or a batch ``(N, D)``) with the last actions
        (``(3,)`` or ``(N, 3)``; zeros when ``None``) appended and normalised as set,
        clipped into :attr:`space` (float32 rounding of a value at a bound)."""
        if self.identity:
            return np.array(obs, dtype=np.float32)  # a copy: callers keep their buffers
        x = np.asarray(obs, dtype=np.float64)
        if self.last_action:
            a = np.zeros(x.shape[:-1] + (3,)) if last_action is None else np.asarray(last_action, dtype=np.float64)
            x = np.concatenate([x, a], axis=-1)
        if self.normalize:
            x = (x - self.centre) / self.scale
        return np.clip(x.astype(np.float32), self.space.low, self.space.high)
