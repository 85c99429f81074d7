//! What the agent sees: the observation's layout, units and bounds, and how an episode
//! assembles it from its sensor readings, its memory and the reference.

use super::reference::Reference;
use crate::plant::{Measurement, Plant};

/// Number of observation elements.
pub const OBS_DIM: usize = 39;

/// Steps ahead of the reference preview in the observation.
pub const PREVIEW_STEPS: [usize; 3] = [1, 5, 10];

/// Centimetres per metre: piston errors, previews and the vertical error are observed in
/// cm, so that typical values lie within +/-10.
const CM: f64 = 100.0;

/// Pressures are observed in units of 10 MPa (100 bar): 0-4.5 over the relief range.
const P_UNIT_PA: f64 = 1e7;

/// Milliradians per radian: the base's pitch is observed in mrad (a lifting front is a
/// few mrad to tens of mrad).
const MRAD: f64 = 1000.0;

/// Layout of the observation: name, unit, lower bound, upper bound. Values are clipped to
/// the bounds. Errors are reference minus measurement. Units are chosen so that typical
/// values lie within about +/-10 without running statistics (cm for piston and tip
/// errors, 10 MPa for pressures).
///
/// The bounds are what the default plant can reach (the first ones were
/// ±200 cm and ±2000 cm s for every error): joint angles within the resolver's ±pi;
/// joint rates and reference piston velocities within the pump-limited speeds (both
/// pumps' 214.5 L/min into the smaller, rod-side area, over the smallest moment arm
/// `dl/dq` of the stroke); piston errors and previews within each cylinder's stroke (the
/// reference and the piston both lie on it); their integrals within the stroke over a
/// served episode's 30 s; pressures from 0 to above the 36.8 MPa port reliefs; the
/// vertical error within the 1 m tracking limit that terminates an episode.
/// `bounds_follow_from_the_default_plant` (below) derives them from `PlantParams::default()`,
/// and `baselines/tests/observation_bounds.rs` checks that episodes over the paper's grid
/// with the training randomisation and random residuals stay inside them. A scenario that
/// changes the geometry, the pumps or the limits may reach past them: clipped.
pub const OBSERVATION_LAYOUT: [(&str, &str, f64, f64); OBS_DIM] = [
    ("q_boom", "rad (resolver)", -3.15, 3.15),
    ("q_arm", "rad (resolver)", -3.15, 3.15),
    ("q_bucket", "rad (resolver)", -3.15, 3.15),
    (
        "qd_boom",
        "rad/s (backward difference of resolver angles)",
        -1.0,
        1.0,
    ),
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
    (
        "vertical_error",
        "cm (tip above the task line, from resolver angles)",
        -100.0,
        100.0,
    ),
    (
        "base_pitch",
        "mrad (nose up; the base's state, as an inclinometer on the upper structure reads it, noise-free; 0 with the base fixed)",
        -500.0,
        500.0,
    ),
    ("base_pitch_rate", "mrad/s", -1000.0, 1000.0),
];

/// An observation vector laid out as [`OBSERVATION_LAYOUT`].
pub type Observation = [f64; OBS_DIM];

/// Distances ahead of the tip of the optional surface observation
/// ([`SURFACE_AHEAD_LAYOUT`]), m: from the lip to 1.5 m ahead, 3 s of the paper's 0.5 m/s
/// stroke (estimated: what a planner of the next cells would look at; the first within
/// the bucket's 0.3 m edge-and-strip length).
pub const SURFACE_AHEAD_M: [f64; 8] = [0.05, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0, 1.5];

/// Number of elements of the optional surface observation.
pub const SURFACE_AHEAD_DIM: usize = SURFACE_AHEAD_M.len();

/// The ground's height above the task line, cm: the terrain's admissible heights above
/// the soil's surface line (`params::TERRAIN_HEIGHT_M`, +/-3 m) plus the surface's height
/// above the task line (`contact.depth_m`, +/-0.5 m by its declared range).
const SURFACE_BOUND_CM: f64 = 350.0;

/// The optional surface observation (`scenario.observation.surface_ahead`), appended
/// after [`OBSERVATION_LAYOUT`] where a scenario asks for it: the terrain's height above
/// the task line at [`SURFACE_AHEAD_M`] ahead of the tip along the stroke's direction,
/// in cm (as the vertical error), the tip from resolver angles (as `vertical_error`).
/// Bounds: the terrain's admissible heights ([`SURFACE_BOUND_CM`]); in free space (no
/// ground) every element is the lower bound.
pub const SURFACE_AHEAD_LAYOUT: [(&str, &str, f64, f64); SURFACE_AHEAD_DIM] = {
    const U: &str = "cm (the ground's height above the task line, ahead of the tip along the stroke; free space: the lower bound)";
    const B: f64 = SURFACE_BOUND_CM;
    [
        ("surface_ahead_5cm", U, -B, B),
        ("surface_ahead_10cm", U, -B, B),
        ("surface_ahead_20cm", U, -B, B),
        ("surface_ahead_30cm", U, -B, B),
        ("surface_ahead_50cm", U, -B, B),
        ("surface_ahead_75cm", U, -B, B),
        ("surface_ahead_100cm", U, -B, B),
        ("surface_ahead_150cm", U, -B, B),
    ]
};

/// The optional surface observation laid out as [`SURFACE_AHEAD_LAYOUT`].
pub type SurfaceAhead = [f64; SURFACE_AHEAD_DIM];

/// The surface ahead of the tip as [`SURFACE_AHEAD_LAYOUT`] lays it out, clipped to its
/// bounds: the tip of the resolver angles `q` projected on the soil's surface line, the
/// terrain's height there plus `depth_m` (the surface's height above the task line) at
/// each distance ahead along `direction` (the stroke's unit vector).
pub(super) fn surface_ahead(
    plant: &Plant,
    q: &[f64; 3],
    direction: [f64; 2],
    depth_m: f64,
) -> SurfaceAhead {
    let mut o = [-SURFACE_BOUND_CM; SURFACE_AHEAD_DIM];
    let (Some(soil), Some(terrain)) = (plant.params().soil.as_ref(), plant.terrain()) else {
        return o;
    };
    let tip = plant.front().pins(q).tip;
    let (sa, ca) = soil.incline_rad.sin_cos();
    let along = ca * (tip[0] - soil.point_m[0]) + sa * (tip[1] - soil.point_m[1]);
    let ahead = if ca * direction[0] + sa * direction[1] >= 0.0 {
        1.0
    } else {
        -1.0
    };
    for (v, d) in o.iter_mut().zip(SURFACE_AHEAD_M) {
        let h = (depth_m + terrain.height_at(along + ahead * d)) * CM;
        *v = h.clamp(-SURFACE_BOUND_CM, SURFACE_BOUND_CM);
    }
    o
}

/// What an observation is assembled from: the plant and the reference at control step
/// `k`, the latest and previous sensor readings, and the episode's memory.
pub(super) struct ObservationSource<'a> {
    /// The plant (control period, time, forward kinematics).
    pub plant: &'a Plant,
    /// The reference trajectory.
    pub reference: &'a Reference,
    /// Control steps taken.
    pub k: usize,
    /// Latest sensor readings.
    pub meas: &'a Measurement,
    /// Joint angles of the readings before them, rad.
    pub prev_meas_q: &'a [f64; 3],
    /// Integral of the piston errors, m s.
    pub err_int: &'a [f64; 3],
    /// The previous command.
    pub prev_u: &'a [f64; 3],
    /// Duration of the motion, s (progress is time over it).
    pub duration_s: f64,
}

/// The observation laid out as [`OBSERVATION_LAYOUT`], clipped to its bounds.
pub(super) fn observe(src: &ObservationSource) -> Observation {
    let m = src.meas;
    let dt = src.plant.control_period();
    let r = src.reference.at(src.k);
    let s = src.plant.state();
    let mut o = [0.0; OBS_DIM];
    for i in 0..3 {
        o[i] = m.q[i];
        o[3 + i] = (m.q[i] - src.prev_meas_q[i]) / dt;
        o[6 + i] = (r.l[i] - m.piston[i]) * CM;
        o[9 + i] = src.err_int[i] * CM;
        for (j, &ahead) in PREVIEW_STEPS.iter().enumerate() {
            o[12 + 3 * j + i] = (src.reference.at(src.k + ahead).l[i] - m.piston[i]) * CM;
        }
        o[21 + i] = r.ld[i];
        o[26 + i] = m.p_head[i] / P_UNIT_PA;
        o[29 + i] = m.p_rod[i] / P_UNIT_PA;
        o[32 + i] = src.prev_u[i];
    }
    o[24] = m.p_pump[0] / P_UNIT_PA;
    o[25] = m.p_pump[1] / P_UNIT_PA;
    o[35] = (s.time_s / src.duration_s).clamp(0.0, 1.0);
    let tip = src.plant.front().pins(&m.q).tip;
    o[36] = src.reference.normal_offset(tip) * CM;
    o[37] = s.base.pitch_rad * MRAD;
    o[38] = s.base.pitch_rate_radps * MRAD;
    for (v, (_, _, lo, hi)) in o.iter_mut().zip(OBSERVATION_LAYOUT.iter()) {
        *v = v.clamp(*lo, *hi);
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::PlantParams;

    /// The element of `name`'s bounds (symmetric ones: the upper).
    fn bound(name: &str) -> (f64, f64) {
        let e = OBSERVATION_LAYOUT.iter().find(|e| e.0 == name).unwrap();
        (e.2, e.3)
    }

    /// `declared` is the derived value rounded up by less than `step`.
    fn rounded_up(name: &str, declared: f64, derived: f64, step: f64) {
        assert!(
            declared >= derived && declared < derived + step,
            "{name}: declared {declared}, derived {derived}"
        );
    }

    #[test]
    fn the_surface_bounds_follow_from_the_terrain_and_the_depth() {
        let [lo, hi] = crate::params::TERRAIN_HEIGHT_M;
        let depth = crate::task::SCENARIO_RANGES
            .iter()
            .find(|(f, _)| *f == "contact.depth_m")
            .unwrap()
            .1;
        let end = |e| match e {
            crate::params::check::End::Closed(v) => v,
            other => panic!("{other:?}"),
        };
        let (dlo, dhi) = (end(depth.lo()), end(depth.hi()));
        for (name, _, l, h) in SURFACE_AHEAD_LAYOUT {
            assert_eq!((l, h), ((lo + dlo) * CM, (hi + dhi) * CM), "{name}");
            let d: f64 = name
                .trim_start_matches("surface_ahead_")
                .trim_end_matches("cm")
                .parse()
                .unwrap();
            assert!(SURFACE_AHEAD_M.contains(&(d / CM)), "{name}");
        }
    }

    #[test]
    fn bounds_follow_from_the_default_plant() {
        let p = PlantParams::default();
        let plant = crate::Plant::new(p.clone()).unwrap();
        let lk = plant.linkage();
        let cyl = [&p.actuators.boom, &p.actuators.arm, &p.actuators.bucket];
        let both_pumps = 2.0 * p.hydraulics.pump_max_flow_m3ps;
        for (i, link) in ["boom", "arm", "bucket"].iter().enumerate() {
            // Angles: within the resolver's range, which holds the stroke's joint range.
            let [lo, hi] = lk.joint_range(i);
            let (qlo, qhi) = bound(&format!("q_{link}"));
            assert!(qlo <= lo && hi <= qhi && qhi >= std::f64::consts::PI);
            // Pump-limited piston speed and joint rate over the smallest moment arm.
            let v = both_pumps / cyl[i].rod_area();
            let arm_min = (0..=1000)
                .filter_map(|k| lk.piston_geom(i, lo + (hi - lo) * k as f64 / 1000.0))
                .map(|(_, d)| d.abs())
                .fold(f64::MAX, f64::min);
            rounded_up(
                &format!("ld_{link}"),
                bound(&format!("ld_{link}")).1,
                v,
                0.01,
            );
            rounded_up(
                &format!("qd_{link}"),
                bound(&format!("qd_{link}")).1,
                v / arm_min,
                0.1,
            );
            // Errors and previews: the stroke, in cm; their integral over 30 s.
            let stroke_cm = lk.stroke(i) * CM;
            for name in [
                format!("e_l_{link}"),
                format!("preview1_{link}"),
                format!("preview5_{link}"),
                format!("preview10_{link}"),
            ] {
                rounded_up(&name, bound(&name).1, stroke_cm, 1e-9);
            }
            let int = format!("int_e_l_{link}");
            rounded_up(&int, bound(&int).1, 30.0 * stroke_cm, 1e-6);
        }
        // Pressures: above the port reliefs' cracking pressure, from zero (less sensor noise).
        assert!(bound("p_head_boom").1 * P_UNIT_PA > p.hydraulics.port_relief.cracking_pa);
        // The vertical error: within the default tracking limit that terminates.
        let limit = crate::task::scenario::Limits::default().max_tracking_error_m;
        assert_eq!(bound("vertical_error"), (-limit * CM, limit * CM));
        for (name, _, lo, hi) in OBSERVATION_LAYOUT {
            assert!(lo < hi, "{name}");
        }
    }
}
