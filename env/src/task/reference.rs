//! Straight-line reference trajectories: a tip path along a line of any incline with a
//! smooth speed profile and a constant bucket attack angle, through closed-form inverse
//! kinematics to joint angles and piston displacements with their first two derivatives.

use crate::linkage::Linkage;
use crate::mechanics::RigidFront;
use crate::params::LINK_NAMES;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// The straight line to follow.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LineSpec {
    /// Incline of the task surface, deg, positive = rising away from the machine (+x).
    /// Any value in [-45, 45].
    pub incline_deg: f64,
    /// Tooth-tip start point (the stretched end) in the base frame, m. `None`: the preset
    /// of [`default_start`] for the incline.
    pub start_m: Option<[f64; 2]>,
    /// Path length, m. Default 4 (the paper).
    pub length_m: f64,
    /// Duration of the motion, s. Default 8 (the paper: 4 m in 8 s).
    pub duration_s: f64,
    /// Duration of each smooth speed ramp (start and end), s. Default 1.6: with a
    /// raised-cosine ramp the peak speed is `v_avg / (1 - ramp / duration)` = 0.625 m/s,
    /// inside the paper's Fig. 10 band of 0.6-0.7 m/s.
    pub ramp_s: f64,
    /// Bucket attack angle: angle of the bucket line (bucket pin to tooth tip) from the
    /// surface direction pointing away from the machine, counter-clockwise, deg. Held
    /// constant. Default -125 (teeth pointing down towards the machine, 55 deg to the
    /// surface, a scraping pose).
    pub attack_deg: f64,
}

impl Default for LineSpec {
    fn default() -> Self {
        Self { incline_deg: 0.0, start_m: None, length_m: 4.0, duration_s: 8.0, ramp_s: 1.6, attack_deg: -125.0 }
    }
}

/// Preset start point for an incline, m: the line's midpoint is placed at (5.6, -1.95)
/// (level ground 1.95 m below the boom foot) for rising surfaces and moved up and in for
/// falling ones ((5.0, -1.2) at -30 deg), so that the paper's three lines are inside the
/// workspace with margin; the start is 2 m out along the surface.
pub fn default_start(incline_deg: f64) -> [f64; 2] {
    let f = (-incline_deg / 30.0).max(0.0);
    let mid = [5.6 - 0.6 * f, -1.95 + 0.75 * f];
    let a = incline_deg.to_radians();
    [mid[0] + 2.0 * a.cos(), mid[1] + 2.0 * a.sin()]
}

/// Why a reference cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReferenceError {
    /// A specification value is out of range.
    #[error("invalid line: `{field}` = {value}: {reason}")]
    Spec {
        /// Field name.
        field: &'static str,
        /// Value.
        value: f64,
        /// Constraint.
        reason: &'static str,
    },
    /// A point of the path cannot be reached within the joint ranges and strokes.
    #[error("line infeasible at point {index} (t = {t:.2} s, tip = ({x:.3}, {y:.3}) m): {reason}")]
    Infeasible {
        /// Index of the first failing sample (10 ms apart).
        index: usize,
        /// Its time, s.
        t: f64,
        /// Tip x, m.
        x: f64,
        /// Tip y, m.
        y: f64,
        /// What fails.
        reason: String,
    },
}

/// Closed-form inverse kinematics (elbow up): joint angles for a tip position and an
/// absolute bucket-line angle `phi3`, in this crate's conventions (the paper's eqs. 27-29
/// in the form `q_arm = acos(...)`, `q_boom = atan2(y_a, x_a) + acos(...)`,
/// `q_bucket = q_boom - q_arm - phi3`). `None` when the bucket pin is out of reach.
pub fn inverse_kinematics(lengths: [f64; 3], tip: [f64; 2], phi3: f64) -> Option<[f64; 3]> {
    let [l1, l2, l3] = lengths;
    let xa = tip[0] - l3 * phi3.cos();
    let ya = tip[1] - l3 * phi3.sin();
    let r2 = xa * xa + ya * ya;
    let r = r2.sqrt();
    let c_arm = (r2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2);
    let c_boom = (r2 + l1 * l1 - l2 * l2) / (2.0 * r * l1);
    if !(c_arm.abs() <= 1.0 && c_boom.abs() <= 1.0 && r > 0.0) {
        return None;
    }
    let q_arm = c_arm.acos();
    let q_boom = ya.atan2(xa) + c_boom.acos();
    Some([q_boom, q_arm, q_boom - q_arm - phi3])
}

/// Arc length, speed and acceleration along the path at time `t`: raised-cosine speed
/// ramps of length `ramp` at both ends, constant peak speed between.
fn profile(spec: &LineSpec, t: f64) -> (f64, f64, f64) {
    let (tt, ta, len) = (spec.duration_s, spec.ramp_s, spec.length_m);
    let vp = len / (tt - ta);
    let ramp = |t: f64| {
        // s, v, a of the accelerating ramp from rest.
        let w = PI / ta;
        (0.5 * vp * (t - (w * t).sin() / w), 0.5 * vp * (1.0 - (w * t).cos()), 0.5 * vp * w * (w * t).sin())
    };
    if t <= 0.0 {
        (0.0, 0.0, 0.0)
    } else if t < ta {
        ramp(t)
    } else if t <= tt - ta {
        (0.5 * vp * ta + vp * (t - ta), vp, 0.0)
    } else if t < tt {
        let (s, v, a) = ramp(tt - t);
        (len - s, v, -a)
    } else {
        (len, 0.0, 0.0)
    }
}

/// One sample of the reference.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RefPoint {
    /// Time, s.
    pub t: f64,
    /// Tooth-tip position, m.
    pub tip: [f64; 2],
    /// Tip velocity, m/s.
    pub tip_rate: [f64; 2],
    /// Joint angles, rad.
    pub q: [f64; 3],
    /// Joint rates, rad/s.
    pub qd: [f64; 3],
    /// Joint accelerations, rad/s^2.
    pub qdd: [f64; 3],
    /// Piston displacements `l_d`, m.
    pub l: [f64; 3],
    /// Piston velocities `l_d'`, m/s.
    pub ld: [f64; 3],
    /// Piston accelerations `l_d''`, m/s^2.
    pub ldd: [f64; 3],
}

/// A sampled reference trajectory, one point per control period from t = 0 to the end of
/// the motion plus the settle time (held at the end point).
#[derive(Debug, Clone, PartialEq)]
pub struct Reference {
    /// The line.
    pub spec: LineSpec,
    /// Start point used, m.
    pub start: [f64; 2],
    /// Unit vector of motion along the surface (towards the machine).
    pub direction: [f64; 2],
    /// Unit normal of the surface, pointing up out of the soil.
    pub normal: [f64; 2],
    /// Absolute angle of the bucket line, rad.
    pub bucket_angle: f64,
    /// Control period, s.
    pub dt: f64,
    /// Samples.
    pub points: Vec<RefPoint>,
}

impl Reference {
    /// Builds and checks the reference. Every sample must be reachable, inside the joint
    /// ranges with `margin_rad` to spare, and so inside the strokes; the error names the
    /// first sample that fails.
    pub fn new(spec: &LineSpec, front: &RigidFront, linkage: &Linkage, dt: f64, settle_s: f64, margin_rad: f64) -> Result<Self, ReferenceError> {
        let bad = |field, value, reason| Err(ReferenceError::Spec { field, value, reason });
        if !(spec.incline_deg.is_finite() && spec.incline_deg.abs() <= 45.0) {
            return bad("incline_deg", spec.incline_deg, "must be within [-45, 45]");
        }
        if !(spec.length_m.is_finite() && spec.length_m > 0.0 && spec.length_m <= 20.0) {
            return bad("length_m", spec.length_m, "must be in (0, 20]");
        }
        if !(spec.duration_s.is_finite() && spec.duration_s > 0.0 && spec.duration_s <= 600.0) {
            return bad("duration_s", spec.duration_s, "must be in (0, 600]");
        }
        if !(spec.ramp_s.is_finite() && spec.ramp_s > 0.0 && spec.ramp_s <= 0.5 * spec.duration_s) {
            return bad("ramp_s", spec.ramp_s, "must be in (0, duration_s / 2]");
        }
        if !(spec.attack_deg.is_finite() && spec.attack_deg.abs() <= 180.0) {
            return bad("attack_deg", spec.attack_deg, "must be within [-180, 180]");
        }
        if !(settle_s.is_finite() && (0.0..=60.0).contains(&settle_s)) {
            return bad("settle_s", settle_s, "must be in [0, 60]");
        }
        let start = spec.start_m.unwrap_or_else(|| default_start(spec.incline_deg));
        if !(start[0].is_finite() && start[1].is_finite()) {
            return bad("start_m", f64::NAN, "must be finite");
        }
        let a = spec.incline_deg.to_radians();
        let direction = [-a.cos(), -a.sin()];
        let normal = [-a.sin(), a.cos()];
        let phi3 = a + spec.attack_deg.to_radians();
        let lengths = front.lengths();
        let n = ((spec.duration_s + settle_s) / dt).round() as usize;
        let mut points = Vec::with_capacity(n + 1);
        for k in 0..=n {
            let t = k as f64 * dt;
            let (s, v, acc) = profile(spec, t);
            let tip = [start[0] + s * direction[0], start[1] + s * direction[1]];
            let fail = |reason: String| ReferenceError::Infeasible { index: k, t, x: tip[0], y: tip[1], reason };
            let q = inverse_kinematics(lengths, tip, phi3).ok_or_else(|| fail("bucket pin out of reach of boom and arm".into()))?;
            for i in 0..3 {
                let [lo, hi] = linkage.joint_range(i);
                if q[i] < lo + margin_rad || q[i] > hi - margin_rad {
                    return Err(fail(format!(
                        "{} angle {:.2} deg outside its stroke range {:.2}..{:.2} deg (less a {:.1} deg margin)",
                        LINK_NAMES[i],
                        q[i].to_degrees(),
                        lo.to_degrees(),
                        hi.to_degrees(),
                        margin_rad.to_degrees()
                    )));
                }
            }
            // Joint rates and accelerations from the two-link pin kinematics:
            // [L1 n1, L2 n2] [phi1', phi2'] = a', and the same matrix times the angular
            // accelerations = a'' + L1 phi1'^2 e1 + L2 phi2'^2 e2 (phi3 constant).
            let tip_rate = [v * direction[0], v * direction[1]];
            let tip_acc = [acc * direction[0], acc * direction[1]];
            let (p1, p2) = (q[0], q[0] - q[1]);
            let (s1, c1) = p1.sin_cos();
            let (s2, c2) = p2.sin_cos();
            let (l1, l2) = (lengths[0], lengths[1]);
            let m = [[-l1 * s1, -l2 * s2], [l1 * c1, l2 * c2]];
            let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
            if det.abs() < 1e-6 {
                return Err(fail("boom and arm are stretched straight (singular posture)".into()));
            }
            let solve = |b: [f64; 2]| [(b[0] * m[1][1] - m[0][1] * b[1]) / det, (m[0][0] * b[1] - m[1][0] * b[0]) / det];
            let [w1, w2] = solve(tip_rate);
            let [a1, a2] = solve([tip_acc[0] + l1 * w1 * w1 * c1 + l2 * w2 * w2 * c2, tip_acc[1] + l1 * w1 * w1 * s1 + l2 * w2 * w2 * s2]);
            let qd = [w1, w1 - w2, w2];
            let qdd = [a1, a1 - a2, a2];
            let mut l = [0.0; 3];
            let mut ld = [0.0; 3];
            let mut ldd = [0.0; 3];
            for i in 0..3 {
                let (li, ji) = linkage.piston_geom(i, q[i]).ok_or_else(|| fail(format!("{} linkage cannot close", LINK_NAMES[i])))?;
                // d^2 l / dq^2 by a central difference of the exact moment arm.
                let h = 1e-6;
                let jp = linkage.piston_geom(i, q[i] + h).map(|g| g.1);
                let jm = linkage.piston_geom(i, q[i] - h).map(|g| g.1);
                let (Some(jp), Some(jm)) = (jp, jm) else {
                    return Err(fail(format!("{} linkage cannot close", LINK_NAMES[i])));
                };
                let dj = (jp - jm) / (2.0 * h);
                if li < 0.0 || li > linkage.stroke(i) {
                    return Err(fail(format!("{} piston {li:.4} m outside its stroke", LINK_NAMES[i])));
                }
                l[i] = li;
                ld[i] = ji * qd[i];
                ldd[i] = ji * qdd[i] + dj * qd[i] * qd[i];
            }
            points.push(RefPoint { t, tip, tip_rate, q, qd, qdd, l, ld, ldd });
        }
        Ok(Self { spec: spec.clone(), start, direction, normal, bucket_angle: phi3, dt, points })
    }

    /// The sample at control step `k` (held at the last one beyond the end).
    pub fn at(&self, k: usize) -> &RefPoint {
        &self.points[k.min(self.points.len() - 1)]
    }

    /// Signed distance of a point from the task line along its normal, m (positive above
    /// the surface).
    pub fn normal_offset(&self, p: [f64; 2]) -> f64 {
        self.normal[0] * (p[0] - self.start[0]) + self.normal[1] * (p[1] - self.start[1])
    }

    /// Samples in the motion (t <= duration).
    pub fn motion_len(&self) -> usize {
        (self.spec.duration_s / self.dt).round() as usize + 1
    }
}
