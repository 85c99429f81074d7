"""A default server's observation layouts and the default plant's joint ranges, generated
from the server's spec (``server/src/cmd/spec.rs``, its layouts
``excavator_env::task::OBSERVATION_LAYOUT`` and ``SURFACE_AHEAD_LAYOUT``) and from
``PlantParams::default()`` by that file's test (``UPDATE_GOLDEN=1 cargo test -p
excavator-server --lib`` rewrites it): do not edit.

A connected client takes its layouts from the server's ``Spec``; this copy is what the
client knows without one: the default plant's joint ranges, which the spec does not carry
(``spaces.NORMALIZATION`` centres and scales the joint angles by them), the observation's
length where no spec is at hand, and the elements' indices by name for the tests.
"""

#: ``Spec.observation``: ``(name, unit, low, high)`` per element.
OBSERVATION = (
    ("q_boom", "rad (resolver)", -3.15, 3.15),
    ("q_arm", "rad (resolver)", -3.15, 3.15),
    ("q_bucket", "rad (resolver)", -3.15, 3.15),
    ("qd_boom", "rad/s (backward difference of resolver angles)", -1.0, 1.0),
    ("qd_arm", "rad/s", -4.1, 4.1),
    ("qd_bucket", "rad/s", -10.5, 10.5),
    ("e_l_boom", "cm (l_d - l)", -126.0, 126.0),
    ("e_l_arm", "cm", -150.4, 150.4),
    ("e_l_bucket", "cm", -110.4, 110.4),
    ("int_e_l_boom", "cm s (integral of e_l)", -3780.0, 3780.0),
    ("int_e_l_arm", "cm s", -4512.0, 4512.0),
    ("int_e_l_bucket", "cm s", -3312.0, 3312.0),
    ("preview1_boom", "cm (l_d(t + 10 ms) - l)", -126.0, 126.0),
    ("preview1_arm", "cm", -150.4, 150.4),
    ("preview1_bucket", "cm", -110.4, 110.4),
    ("preview5_boom", "cm (l_d(t + 50 ms) - l)", -126.0, 126.0),
    ("preview5_arm", "cm", -150.4, 150.4),
    ("preview5_bucket", "cm", -110.4, 110.4),
    ("preview10_boom", "cm (l_d(t + 100 ms) - l)", -126.0, 126.0),
    ("preview10_arm", "cm", -150.4, 150.4),
    ("preview10_bucket", "cm", -110.4, 110.4),
    ("ld_boom", "m/s (reference piston velocity)", -0.64, 0.64),
    ("ld_arm", "m/s", -0.95, 0.95),
    ("ld_bucket", "m/s", -1.14, 1.14),
    ("p_pump1", "10 MPa", -0.01, 4.5),
    ("p_pump2", "10 MPa", -0.01, 4.5),
    ("p_head_boom", "10 MPa", -0.01, 4.5),
    ("p_head_arm", "10 MPa", -0.01, 4.5),
    ("p_head_bucket", "10 MPa", -0.01, 4.5),
    ("p_rod_boom", "10 MPa", -0.01, 4.5),
    ("p_rod_arm", "10 MPa", -0.01, 4.5),
    ("p_rod_bucket", "10 MPa", -0.01, 4.5),
    ("u_prev_boom", "1 (previous command)", -1.0, 1.0),
    ("u_prev_arm", "1", -1.0, 1.0),
    ("u_prev_bucket", "1", -1.0, 1.0),
    ("progress", "1 (t / motion duration, clipped)", 0.0, 1.0),
    ("vertical_error", "cm (tip above the task line, from resolver angles)", -100.0, 100.0),
    ("base_pitch", "mrad (nose up; the base's state, as an inclinometer on the upper structure reads it, noise-free; 0 with the base fixed)", -500.0, 500.0),
    ("base_pitch_rate", "mrad/s", -1000.0, 1000.0),
)

#: ``Spec.surface_ahead``: the optional surface observation, ``(name, unit, low, high)``.
SURFACE_AHEAD = (
    ("surface_ahead_5cm", "cm (the ground's height above the task line, ahead of the tip along the stroke; free space: the lower bound)", -350.0, 350.0),
    ("surface_ahead_10cm", "cm (the ground's height above the task line, ahead of the tip along the stroke; free space: the lower bound)", -350.0, 350.0),
    ("surface_ahead_20cm", "cm (the ground's height above the task line, ahead of the tip along the stroke; free space: the lower bound)", -350.0, 350.0),
    ("surface_ahead_30cm", "cm (the ground's height above the task line, ahead of the tip along the stroke; free space: the lower bound)", -350.0, 350.0),
    ("surface_ahead_50cm", "cm (the ground's height above the task line, ahead of the tip along the stroke; free space: the lower bound)", -350.0, 350.0),
    ("surface_ahead_75cm", "cm (the ground's height above the task line, ahead of the tip along the stroke; free space: the lower bound)", -350.0, 350.0),
    ("surface_ahead_100cm", "cm (the ground's height above the task line, ahead of the tip along the stroke; free space: the lower bound)", -350.0, 350.0),
    ("surface_ahead_150cm", "cm (the ground's height above the task line, ahead of the tip along the stroke; free space: the lower bound)", -350.0, 350.0),
)

#: The joint range of each link that its cylinder's stroke allows, ``(low, high)`` rad, of
#: the default plant (``PlantParams::default()``).
JOINT_RANGES_RAD = {
    "boom": (-0.5688200322662094, 0.895770486826637),
    "arm": (0.2627743576383059, 2.706488458262169),
    "bucket": (-0.5800155145142185, 3.0332939099548692),
}
