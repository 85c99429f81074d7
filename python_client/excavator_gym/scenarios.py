"""Scenarios as the server takes them, and the default training and evaluation sets.

A scenario is a preset name (``free-m30``, ``free-0``, ``free-p30``, ``gravel-m30``,
``gravel-0``, ``gravel-p30``), or a dict of ``Scenario`` fields (see
``excavator_env::task::Scenario``) merged by the server over the default scenario or over
its ``"preset"`` (a preset name, or itself a scenario dict), e.g.
``{"preset": "gravel-0", "payload_kg": 500, "line": {"incline_deg": 10}}``. The client never
merges scenarios itself (:func:`with_overrides` only nests them).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Union

Scenario = Union[str, dict]

# Parameter variations drawn from each episode's seed: the range a residual policy is
# trained on. Wide enough that a learned residual meets the load and oil conditions of the
# held-out scenarios inside its training range (the baselines' robustness ranges are front
# mass +/-20 %, payload 0-500 kg and bulk modulus -25 %, their valid range): payload to
# 600 kg, oil +/-35 %, so the residual also meets machines where the baseline is weak.
# Not wider: with payloads to 1000 kg and oil to +/-40 % TDCSA-ISS itself terminated 2 of
# 48 training episodes and its RMS error reached 6.8 cm, so a few extreme draws, which
# carry no learning signal, dominated the training objective.
TRAIN_RANDOMIZATION = {
    "front_mass_rel": 0.2, "bulk_modulus_rel": 0.35, "payload_kg": [0.0, 600.0],
    "valve_gain_rel": 0.1, "friction_rel": 0.2,
}


def _named(name: str, base: str, **fields: Any) -> dict:
    return {"preset": base, "name": name, **fields}


# What `train_residual` trains on by default.
TRAIN_SCENARIOS: list[Scenario] = [
    _named("train-free-m30", "free-m30", randomization=TRAIN_RANDOMIZATION),
    _named("train-free-0", "free-0", randomization=TRAIN_RANDOMIZATION),
    _named("train-free-p30", "free-p30", randomization=TRAIN_RANDOMIZATION),
    _named("train-gravel-0", "gravel-0", randomization=TRAIN_RANDOMIZATION),
    _named("train-gravel-m20", "gravel-0", line={"incline_deg": -20.0}, randomization=TRAIN_RANDOMIZATION),
    _named("train-gravel-p20", "gravel-0", line={"incline_deg": 20.0}, randomization=TRAIN_RANDOMIZATION),
]

# What `compare` evaluates by default: the paper's grid, plus inclines, payloads and oil
# conditions the default training set does not contain (marked held_out).
COMPARE_SCENARIOS: list[tuple[Scenario, bool]] = [
    ("free-m30", False),
    ("free-0", False),
    ("free-p30", False),
    ("gravel-0", False),
    ("gravel-m30", True),
    ("gravel-p30", True),
    (_named("free-m15", "free-0", line={"incline_deg": -15.0}), True),
    (_named("free-p15", "free-0", line={"incline_deg": 15.0}), True),
    (_named("gravel-p10-500kg", "gravel-0", line={"incline_deg": 10.0}, payload_kg=500.0), True),
    (_named("free-0-bulk-m30", "free-0", plant={"hydraulics": {"bulk_modulus_pa": 0.84e9}}), True),
]


# For developing a recipe without looking at the held-out set: the paper's training grid,
# then inclines, a payload and an oil stiffness that neither the training set nor
# COMPARE_SCENARIOS contains (``compare --scenarios validation``). train_residual's
# settings were chosen on these; the held-out rows of COMPARE_SCENARIOS were measured only
# with the final recipe.
VALIDATION_SCENARIOS: list[tuple[Scenario, bool]] = [
    ("free-m30", False),
    ("free-0", False),
    ("free-p30", False),
    ("gravel-0", False),
    (_named("v-free-m25", "free-0", line={"incline_deg": -25.0}), True),
    (_named("v-free-p5", "free-0", line={"incline_deg": 5.0}), True),
    (_named("v-gravel-m10", "gravel-0", line={"incline_deg": -10.0}), True),
    (_named("v-gravel-p25", "gravel-0", line={"incline_deg": 25.0}), True),
    (_named("v-gravel-m5-400kg", "gravel-0", line={"incline_deg": -5.0}, payload_kg=400.0), True),
    (_named("v-free-p10-bulk-m25", "free-0", line={"incline_deg": 10.0}, plant={"hydraulics": {"bulk_modulus_pa": 0.9e9}}), True),
]


def to_json(s: Scenario | None) -> str:
    """The ``scenario_json`` string of the protocol."""
    if s is None:
        return ""
    if isinstance(s, str):
        return s
    return json.dumps(s)


def with_overrides(base: Scenario | None, overrides: dict) -> dict:
    """A scenario that is ``base`` with ``overrides`` merged over it, for the server to
    merge: ``{"preset": base, **overrides}`` (``base`` a preset name, a scenario dict or its
    JSON text; no ``"preset"`` over the default scenario). The merge itself (field by field,
    a contact ``mode`` change replacing the contact) is the server's, written once in
    ``parse_scenario``; nothing is merged here."""
    if isinstance(base, str):
        base = json.loads(base) if base.strip().startswith("{") else base.strip()
    if base is None or base == "":
        return dict(overrides)
    return {"preset": base, **overrides}


def name_of(s: Scenario | None) -> str:
    """The name a scenario's episodes report (as the server names it): its ``"name"``,
    else its preset's, else ``"free-0"`` (the default scenario's) for no scenario and
    ``"custom"`` for fields over the default."""
    if s is None or s == "":
        return "free-0"
    if isinstance(s, str):
        if not s.strip().startswith("{"):
            return s.strip()
        s = json.loads(s)
    if s.get("name"):
        return s["name"]
    return name_of(s["preset"]) if s.get("preset") else "custom"


def read_file(path: str | Path) -> dict:
    """One scenario from a file, as ``excavator eval --scenario FILE`` reads it: JSON
    (``.json``) or TOML (any other extension; needs Python 3.11's ``tomllib``), a table of
    ``Scenario`` fields with an optional ``"preset"``. The server merges it (the client
    sends it as it is), so one file means one scenario for ``eval``, ``serve`` and this
    client."""
    path = Path(path)
    text = path.read_text()
    if path.suffix == ".json":
        doc = json.loads(text)
    else:
        try:
            import tomllib
        except ModuleNotFoundError as e:  # Python 3.10
            raise ValueError(f"{path}: TOML scenario files need Python 3.11 (tomllib); write it as JSON") from e
        doc = tomllib.loads(text)
    if not isinstance(doc, dict):
        raise ValueError(f"{path}: expected a table of scenario fields")
    return doc


def load_file(path: str) -> list[tuple[Scenario, bool]]:
    """A scenario set from a JSON file: a list of scenarios (preset names or dicts); a dict
    may carry ``"held_out": true``."""
    items = json.loads(Path(path).read_text())
    if not isinstance(items, list):
        raise ValueError(f"{path}: expected a JSON list of scenarios")
    out = []
    for s in items:
        held = bool(s.pop("held_out", False)) if isinstance(s, dict) else False
        out.append((s, held))
    return out
