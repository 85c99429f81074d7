"""The fields of a ``StepReply`` in wire order, generated from ``protocol/src/step.rs``
by ``protocol/tests/schema.rs`` (``UPDATE_GOLDEN=1 cargo test -p excavator-protocol``
rewrites it): do not edit. ``wire.py`` builds the step reply's codec from it.

Each field is a dict: ``name``; ``type``, one of ``"f64"``, ``"bool"``, ``"str"`` and
``"vec<f64>"``; ``length``, ``None`` for one value, an ``int`` for exactly that many
elements, ``"observation"`` for as many as ``Spec.observation`` has fields,
``"surface_ahead"`` for none or as many as ``Spec.surface_ahead`` has; ``max_bytes``, a
text's longest in bytes of UTF-8 (``None`` for the others); ``unit``; ``meaning``.
"""

FIELDS = (
    {"name": "obs", "type": "vec<f64>", "length": "observation", "max_bytes": None, "unit": "see `Spec.observation`", "meaning": "Observation after the step, laid out as `Spec.observation`."},
    {"name": "reward", "type": "f64", "length": None, "max_bytes": None, "unit": "1", "meaning": "Reward of the step, in [0, 1]."},
    {"name": "terminated", "type": "bool", "length": None, "max_bytes": None, "unit": "", "meaning": "The episode ended by failure."},
    {"name": "truncated", "type": "bool", "length": None, "max_bytes": None, "unit": "", "meaning": "The episode ended by time."},
    {"name": "time_s", "type": "f64", "length": None, "max_bytes": None, "unit": "s", "meaning": "Episode time after the step."},
    {"name": "vertical_error_m", "type": "f64", "length": None, "max_bytes": None, "unit": "m", "meaning": "True tip height above the task line."},
    {"name": "termination", "type": "str", "length": None, "max_bytes": 1024, "unit": "", "meaning": "Why the episode terminated; empty if it did not."},
    {"name": "joint_error_rad", "type": "vec<f64>", "length": 3, "max_bytes": None, "unit": "rad", "meaning": "Reference minus true joint angles (boom, arm, bucket)."},
    {"name": "command", "type": "vec<f64>", "length": 3, "max_bytes": None, "unit": "1", "meaning": "Valve commands applied in this step (boom, arm, bucket; in residual mode TDCSA-ISS's command with the residual acting on it)."},
    {"name": "pins_m", "type": "vec<f64>", "length": 6, "max_bytes": None, "unit": "m", "meaning": "Arm pin, bucket pin and tooth tip after the step, as x, y pairs."},
    {"name": "reward_terms", "type": "vec<f64>", "length": 3, "max_bytes": None, "unit": "1", "meaning": "The reward's costs: vertical, joint, command rate (each in [0, its weight]); `reward = 1 - sum`."},
    {"name": "soil_tangential_force_n", "type": "f64", "length": None, "max_bytes": None, "unit": "N", "meaning": "The soil's force on the bucket along the surface after the step (support, its friction, cutting, the pile's drag), magnitude; 0 in free space."},
    {"name": "soil_normal_force_n", "type": "f64", "length": None, "max_bytes": None, "unit": "N", "meaning": "The same force normal to the surface, magnitude; 0 in free space."},
    {"name": "soil_penetration_m", "type": "f64", "length": None, "max_bytes": None, "unit": "m", "meaning": "Depth of the tip below the ground (0 above it); 0 in free space."},
    {"name": "soil_cut_m3", "type": "f64", "length": None, "max_bytes": None, "unit": "m^3", "meaning": "Soil cut so far in the episode, in place; 0 in free space."},
    {"name": "soil_carried_m3", "type": "f64", "length": None, "max_bytes": None, "unit": "m^3", "meaning": "Soil in the bucket, in place; 0 in free space."},
    {"name": "soil_pile_m3", "type": "f64", "length": None, "max_bytes": None, "unit": "m^3", "meaning": "Soil in the pile ahead of the edge, in place; 0 in free space."},
    {"name": "soil_spilt_m3", "type": "f64", "length": None, "max_bytes": None, "unit": "m^3", "meaning": "Soil spilt so far, in place; 0 in free space."},
    {"name": "base_pitch_deg", "type": "f64", "length": None, "max_bytes": None, "unit": "deg", "meaning": "The machine base's pitch after the step, nose up; 0 with the base fixed."},
    {"name": "surface_ahead", "type": "vec<f64>", "length": "surface_ahead", "max_bytes": None, "unit": "see `Spec.surface_ahead`", "meaning": "The optional surface observation after the step, laid out as `Spec.surface_ahead`; empty unless the scenario's `observation.surface_ahead` is on."},
)
