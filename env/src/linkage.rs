//! Cylinder geometry: cylinder length as a function of joint angle, and its derivative
//! (the Jacobian that maps cylinder force to joint torque by virtual work,
//! `tau_i = F_i dl_i/dq_i`).
//!
//! Boom and arm cylinders form triangles with their joint; the bucket cylinder drives the
//! bucket through a four-bar linkage (side link on the arm, H-link on the bucket).
//! Each cylinder length depends on its own joint angle only, so the Jacobian is diagonal.

use crate::error::ParamError;
use crate::lanes::{div2, sqrt2};
use crate::mechanics::rot;
use crate::params::{ActuatorParams, LinkageParams, LINK_NAMES};

/// The cylinder mounting geometry with the link lengths it needs.
#[derive(Debug, Clone)]
pub struct Linkage {
    g: LinkageParams,
    boom_length: f64,
    arm_length: f64,
    retracted: [f64; 3],
    stroke: [f64; 3],
    /// Joint angle at zero piston displacement and at full stroke, rad (ordered low, high).
    range: [[f64; 2]; 3],
}

impl Linkage {
    /// Builds the geometry and finds the joint range of each stroke. Fails if a cylinder
    /// length is not monotonic over its stroke or the four-bar cannot close.
    pub fn new(a: &ActuatorParams, boom_length: f64, arm_length: f64) -> Result<Self, ParamError> {
        let cyl = a.cylinders();
        let mut me = Self {
            g: a.linkage.clone(),
            boom_length,
            arm_length,
            retracted: cyl.map(|c| c.retracted_length_m),
            stroke: cyl.map(|c| c.stroke_m),
            range: [[0.0; 2]; 3],
        };
        for i in 0..3 {
            me.range[i] = me.find_range(i)?;
        }
        Ok(me)
    }

    /// Scans a joint for the angles where the piston displacement is 0 and full stroke.
    fn find_range(&self, i: usize) -> Result<[f64; 2], ParamError> {
        let err = |reason: &str| ParamError::NonPhysical {
            field: format!("actuators.linkage ({})", LINK_NAMES[i]),
            value: f64::NAN,
            reason: reason.to_string(),
        };
        // Coarse scan over (-pi, pi) for the interval where 0 <= l <= stroke with dl/dq > 0.
        let n = 3600;
        let mut lo: Option<f64> = None;
        let mut hi: Option<f64> = None;
        let mut prev: Option<(f64, f64)> = None;
        for k in 0..=n {
            let q = -std::f64::consts::PI + 2.0 * std::f64::consts::PI * k as f64 / n as f64;
            let Some((l, _)) = self.piston_geom(i, q) else {
                prev = None;
                continue;
            };
            if let Some((q0, l0)) = prev {
                if l0 < 0.0 && l >= 0.0 && lo.is_none() {
                    lo = Some(self.bisect(i, q0, q, 0.0));
                }
                if l0 <= self.stroke[i] && l > self.stroke[i] && lo.is_some() && hi.is_none() {
                    hi = Some(self.bisect(i, q0, q, self.stroke[i]));
                }
            }
            prev = Some((q, l));
        }
        let (Some(lo), Some(hi)) = (lo, hi) else {
            return Err(err("cylinder stroke does not map to a joint range (check mounting points and retracted length)"));
        };
        // The length must increase monotonically over the whole range.
        let m = 400;
        for k in 0..=m {
            let q = lo + (hi - lo) * k as f64 / m as f64;
            match self.piston_geom(i, q) {
                Some((_, j)) if j > 1e-3 => {}
                _ => {
                    return Err(err(
                        "cylinder length is not monotonic over its stroke (moment arm <= 1 mm)",
                    ))
                }
            }
        }
        Ok([lo, hi])
    }

    fn bisect(&self, i: usize, mut a: f64, mut b: f64, target: f64) -> f64 {
        for _ in 0..100 {
            let m = 0.5 * (a + b);
            match self.piston_geom(i, m) {
                Some((l, _)) if l < target => a = m,
                _ => b = m,
            }
        }
        0.5 * (a + b)
    }

    /// Joint range of link `i` given by its cylinder stroke, rad `[low, high]`.
    pub fn joint_range(&self, i: usize) -> [f64; 2] {
        self.range[i]
    }

    /// Piston displacement (cylinder length minus retracted length), m, and its
    /// derivative with respect to the joint angle (moment arm), m/rad, for joint `i` at
    /// angle `q`. `None` where the four-bar cannot close.
    #[inline(always)]
    pub fn piston_geom(&self, i: usize, q: f64) -> Option<(f64, f64)> {
        self.piston_geom_sc(i, q.sin_cos())
    }

    /// As [`Self::piston_geom`], from the sine and cosine of the joint angle.
    #[inline(always)]
    pub fn piston_geom_sc(&self, i: usize, sc: (f64, f64)) -> Option<(f64, f64)> {
        let (len, dlen) = match i {
            0 => self.boom(sc),
            1 => self.arm(sc),
            _ => self.bucket(sc)?,
        };
        Some((len - self.retracted[i], dlen))
    }

    /// Boom cylinder length and d length / d q0.
    #[inline(always)]
    fn boom(&self, (s, c): (f64, f64)) -> (f64, f64) {
        let b = rot(c, s, self.g.boom_cyl_rod_m);
        let d = [
            b[0] - self.g.boom_cyl_base_m[0],
            b[1] - self.g.boom_cyl_base_m[1],
        ];
        let len = (d[0] * d[0] + d[1] * d[1]).sqrt();
        // d b / d q0 = J b = (-b_y, b_x).
        let db = [-b[1], b[0]];
        (len, (d[0] * db[0] + d[1] * db[1]) / len)
    }

    /// Arm cylinder length and d length / d q1 (boom frame).
    #[inline(always)]
    fn arm(&self, (s, c): (f64, f64)) -> (f64, f64) {
        // Rotation by -q1.
        let s = -s;
        let r = rot(c, s, self.g.arm_cyl_rod_m);
        let p = [self.boom_length + r[0], r[1]];
        let d = [
            p[0] - self.g.arm_cyl_base_m[0],
            p[1] - self.g.arm_cyl_base_m[1],
        ];
        let len = (d[0] * d[0] + d[1] * d[1]).sqrt();
        // d r / d q1 = -J r = (r_y, -r_x).
        let dp = [r[1], -r[0]];
        (len, (d[0] * dp[0] + d[1] * dp[1]) / len)
    }

    /// Bucket cylinder length and d length / d q2 through the four-bar (arm frame).
    #[inline(always)]
    fn bucket(&self, (s, c): (f64, f64)) -> Option<(f64, f64)> {
        let g = &self.g;
        // Rotation by -q2.
        let s = -s;
        let r = rot(c, s, g.h_link_pin_m);
        let h = [self.arm_length + r[0], r[1]];
        let dh = [r[1], -r[0]];
        let f = g.side_link_pivot_m;
        let (r1, r2) = (g.side_link_length_m, g.h_link_length_m);
        let fh = [h[0] - f[0], h[1] - f[1]];
        let dist = (fh[0] * fh[0] + fh[1] * fh[1]).sqrt();
        if dist >= r1 + r2 || dist <= (r1 - r2).abs() || dist < 1e-9 {
            return None;
        }
        let a = (r1 * r1 - r2 * r2 + dist * dist) / (2.0 * dist);
        let hh = (r1 * r1 - a * a).max(0.0).sqrt();
        let e = [fh[0] / dist, fh[1] / dist];
        // Rod pin K on the left of F -> H.
        let k = [f[0] + a * e[0] - hh * e[1], f[1] + a * e[1] + hh * e[0]];
        // Velocity of K: (K - F).K' = 0 and (K - H).(K' - H') = 0.
        let u = [k[0] - f[0], k[1] - f[1]];
        let v = [k[0] - h[0], k[1] - h[1]];
        let det = u[0] * v[1] - u[1] * v[0];
        if det.abs() < 1e-12 {
            return None;
        }
        let rhs = v[0] * dh[0] + v[1] * dh[1];
        // Solve [u; v] K' = [0; rhs].
        let dk = [-u[1] * rhs / det, u[0] * rhs / det];
        let base = g.bucket_cyl_base_m;
        let d = [k[0] - base[0], k[1] - base[1]];
        let len = (d[0] * d[0] + d[1] * d[1]).sqrt();
        Some((len, (d[0] * dk[0] + d[1] * dk[1]) / len))
    }

    /// [`Self::piston_geom_sc`] of all three joints at once, as the plant's derivative
    /// needs it: the same geometry with the square roots and divisions paired
    /// ([`crate::lanes`]) and the bucket four-bar's divisions merged into one, so the
    /// results agree with `piston_geom_sc` to rounding (a few ulps). Where the four-bar
    /// cannot close, the bucket gets `(0, 1e-3)`, the plant's fallback.
    #[inline(always)]
    pub(crate) fn piston_geom3(&self, sc: &[(f64, f64); 3]) -> ([f64; 3], [f64; 3]) {
        let g = &self.g;
        // Boom (see `boom`).
        let (s, c) = sc[0];
        let b = rot(c, s, g.boom_cyl_rod_m);
        let d0 = [b[0] - g.boom_cyl_base_m[0], b[1] - g.boom_cyl_base_m[1]];
        let n0 = d0[0] * -b[1] + d0[1] * b[0];
        // Arm (see `arm`).
        let (s, c) = sc[1];
        let r = rot(c, -s, g.arm_cyl_rod_m);
        let d1 = [
            self.boom_length + r[0] - g.arm_cyl_base_m[0],
            r[1] - g.arm_cyl_base_m[1],
        ];
        let n1 = d1[0] * r[1] + d1[1] * -r[0];
        // Bucket four-bar (see `bucket`).
        let (s, c) = sc[2];
        let r = rot(c, -s, g.h_link_pin_m);
        let h = [self.arm_length + r[0], r[1]];
        let dh = [r[1], -r[0]];
        let f = g.side_link_pivot_m;
        let (r1, r2) = (g.side_link_length_m, g.h_link_length_m);
        let fh = [h[0] - f[0], h[1] - f[1]];
        let dist2 = fh[0] * fh[0] + fh[1] * fh[1];
        // K = F + a e + hh e_perp with e = FH / |FH|: the coefficients of FH and its
        // normal, a / |FH| and hh / |FH|, need |FH|^2 only.
        let inv_d2 = 1.0 / dist2;
        let alpha = (r1 * r1 - r2 * r2 + dist2) * (0.5 * inv_d2);
        let beta = (r1 * r1 * inv_d2 - alpha * alpha).max(0.0).sqrt();
        let k = [
            f[0] + alpha * fh[0] - beta * fh[1],
            f[1] + alpha * fh[1] + beta * fh[0],
        ];
        let u = [k[0] - f[0], k[1] - f[1]];
        let v = [k[0] - h[0], k[1] - h[1]];
        let det = u[0] * v[1] - u[1] * v[0];
        let rhs = v[0] * dh[0] + v[1] * dh[1];
        let base = g.bucket_cyl_base_m;
        let d2 = [k[0] - base[0], k[1] - base[1]];
        let [len0, len1] = sqrt2([d0[0] * d0[0] + d0[1] * d0[1], d1[0] * d1[0] + d1[1] * d1[1]]);
        let [j0, j1] = div2([n0, n1], [len0, len1]);
        // d len / d q2 = d . K' / len with K' = (-u_y, u_x) rhs / det; the reciprocals of
        // det and len^2 together, then len from 1 / len (one long operation less on the
        // derivative's critical path).
        let len2_sq = d2[0] * d2[0] + d2[1] * d2[1];
        let [inv_det, inv_len2_sq] = div2([1.0; 2], [det, len2_sq]);
        let inv_len2 = inv_len2_sq.sqrt();
        let len2 = len2_sq * inv_len2;
        let j2 = rhs * (d2[1] * u[0] - d2[0] * u[1]) * inv_det * inv_len2;
        // `bucket`'s conditions on |FH| (squared here) and the determinant.
        let (rs, rd) = (r1 + r2, r1 - r2);
        let closes = !(dist2 >= rs * rs || dist2 <= rd * rd || dist2 < 1e-18 || det.abs() < 1e-12);
        let (l2, j2) = if closes {
            (len2 - self.retracted[2], j2)
        } else {
            (0.0, 1e-3)
        };
        (
            [len0 - self.retracted[0], len1 - self.retracted[1], l2],
            [j0, j1, j2],
        )
    }

    /// Joint angle for a piston displacement (inverse of [`Self::piston_geom`]) by bisection
    /// over the joint range; displacements outside the stroke are clamped.
    pub fn joint_angle(&self, i: usize, l: f64) -> f64 {
        let [lo, hi] = self.range[i];
        let l = l.clamp(0.0, self.stroke[i]);
        let (mut a, mut b) = (lo, hi);
        for _ in 0..80 {
            let m = 0.5 * (a + b);
            match self.piston_geom(i, m) {
                Some((x, _)) if x < l => a = m,
                _ => b = m,
            }
        }
        0.5 * (a + b)
    }

    /// Stroke of cylinder `i`, m.
    pub fn stroke(&self, i: usize) -> f64 {
        self.stroke[i]
    }
}
