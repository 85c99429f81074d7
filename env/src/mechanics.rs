//! Rigid-body mechanics of the planar front: kinematics, mass matrix, velocity-product and
//! gravity terms, energy.
//!
//! The equations are written in absolute link angles `phi` (Kane's method with the
//! partial velocities of each centre of mass) and mapped to the relative joint angles `q`
//! of [`crate::params`] by `phi = T q`, `T = [[1,0,0],[1,-1,0],[1,-1,-1]]`:
//!
//! `M(phi) phi'' + h(phi, phi') + G(phi) = Q`, with, for link `i` and angle `j <= i`,
//! the partial velocity `a_ij = d p_ci / d phi_j`,
//! `M_jk = sum_i m_i a_ij . a_ik + I_j delta_jk`, `h_j = sum_i m_i a_ij . b_i` (`b_i` the
//! centripetal acceleration of centre `i`), `G_j = sum_i m_i g (a_ij)_y`.
//! In joint space `M_q = T^T M T`, and joint torques `tau` enter as `Q = T^-T tau`.

use crate::params::MechanicsParams;
use nalgebra::{Matrix3, Vector2, Vector3};

/// Rotation of a 2-vector by angle `a` given its cosine and sine.
#[inline(always)]
pub(crate) fn rot(c: f64, s: f64, v: [f64; 2]) -> [f64; 2] {
    [c * v[0] - s * v[1], s * v[0] + c * v[1]]
}

/// Absolute link angles from joint angles, rad.
#[inline(always)]
pub fn absolute_angles(q: &[f64; 3]) -> [f64; 3] {
    let p1 = q[0];
    let p2 = p1 - q[1];
    [p1, p2, p2 - q[2]]
}

/// Absolute link angular rates from joint rates, rad/s.
#[inline(always)]
pub fn absolute_rates(qd: &[f64; 3]) -> [f64; 3] {
    absolute_angles(qd)
}

/// Solves `m x = b` for a symmetric positive definite 3x3 `m` with the adjugate (one
/// division). `None` if `m` is not positive definite (checked by its leading minors).
#[inline(always)]
pub fn solve_spd3(m: &Matrix3<f64>, b: &Vector3<f64>) -> Option<Vector3<f64>> {
    let (a, bb, c) = (m[(0, 0)], m[(1, 1)], m[(2, 2)]);
    let (d, e, f) = (m[(1, 0)], m[(2, 1)], m[(2, 0)]);
    // Cofactors of the symmetric matrix [[a, d, f], [d, bb, e], [f, e, c]].
    let c00 = bb * c - e * e;
    let c01 = f * e - d * c;
    let c02 = d * e - bb * f;
    let c11 = a * c - f * f;
    let c12 = d * f - a * e;
    let c22 = a * bb - d * d;
    let det = a * c00 + d * c01 + f * c02;
    if !(a > 0.0 && c22 > 0.0 && det > 0.0) {
        return None;
    }
    let inv = 1.0 / det;
    Some(Vector3::new(
        (c00 * b[0] + c01 * b[1] + c02 * b[2]) * inv,
        (c01 * b[0] + c11 * b[1] + c12 * b[2]) * inv,
        (c02 * b[0] + c12 * b[1] + c22 * b[2]) * inv,
    ))
}

/// Sines and cosines of the absolute angles from those of the joint angles
/// (angle-difference identities: no further trigonometric calls).
#[inline(always)]
pub fn absolute_sin_cos(sq: &[(f64, f64); 3]) -> [(f64, f64); 3] {
    let diff = |(sa, ca): (f64, f64), (sb, cb): (f64, f64)| (sa * cb - ca * sb, ca * cb + sa * sb);
    let p1 = sq[0];
    let p2 = diff(p1, sq[1]);
    let p3 = diff(p2, sq[2]);
    [p1, p2, p3]
}

/// Mass properties of one link prepared for the dynamics.
#[derive(Debug, Clone, Copy)]
struct Body {
    length: f64,
    mass: f64,
    com: [f64; 2],
    inertia: f64,
}

/// The front as a rigid-body system, with the payload merged into the bucket.
#[derive(Debug, Clone)]
pub struct RigidFront {
    bodies: [Body; 3],
    gravity: f64,
}

/// Positions of the pins and the tooth tip in the base frame, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pins {
    /// Boom-arm pin.
    pub arm_pin: [f64; 2],
    /// Arm-bucket pin.
    pub bucket_pin: [f64; 2],
    /// Bucket tooth tip.
    pub tip: [f64; 2],
}

/// Terms of the equations of motion at one state, in absolute angles.
#[derive(Debug, Clone, Copy)]
pub struct Dynamics {
    /// Mass matrix in absolute angles, kg m^2.
    pub mass: Matrix3<f64>,
    /// Velocity-product (Coriolis and centripetal) generalized forces, N m.
    pub velocity_product: Vector3<f64>,
    /// Gravity generalized forces (dV/dphi), N m.
    pub gravity: Vector3<f64>,
}

impl RigidFront {
    /// Builds the rigid-body model from the mechanics parameters.
    pub fn new(p: &MechanicsParams) -> Self {
        let mut bodies = p.links().map(|l| Body { length: l.length_m, mass: l.mass_kg, com: l.com_m, inertia: l.inertia_kgm2 });
        if p.payload_kg > 0.0 {
            let b = bodies[2];
            let mp = p.payload_kg;
            let m = b.mass + mp;
            let c = [(b.mass * b.com[0] + mp * p.payload_com_m[0]) / m, (b.mass * b.com[1] + mp * p.payload_com_m[1]) / m];
            let d2 = |x: [f64; 2]| (x[0] - c[0]).powi(2) + (x[1] - c[1]).powi(2);
            let inertia = b.inertia + b.mass * d2(b.com) + mp * d2(p.payload_com_m);
            bodies[2] = Body { length: b.length, mass: m, com: c, inertia };
        }
        Self { bodies, gravity: p.gravity_mps2 }
    }

    /// Link lengths (boom, arm, bucket pin to tip), m.
    pub fn lengths(&self) -> [f64; 3] {
        self.bodies.map(|b| b.length)
    }

    /// Total mass of the front including payload, kg.
    pub fn total_mass(&self) -> f64 {
        self.bodies.iter().map(|b| b.mass).sum()
    }

    /// Pin and tip positions for joint angles `q`.
    pub fn pins(&self, q: &[f64; 3]) -> Pins {
        let phi = absolute_angles(q);
        let mut p = [0.0f64; 2];
        let mut out = [[0.0; 2]; 3];
        for j in 0..3 {
            let (s, c) = phi[j].sin_cos();
            p[0] += self.bodies[j].length * c;
            p[1] += self.bodies[j].length * s;
            out[j] = p;
        }
        Pins { arm_pin: out[0], bucket_pin: out[1], tip: out[2] }
    }

    /// Tip position and velocity in the base frame, and the tip's partial velocities
    /// `d tip / d phi_j` (columns), for the given absolute angles' sines and cosines.
    #[inline(always)]
    pub(crate) fn tip_jacobian(&self, sc: &[(f64, f64); 3]) -> ([f64; 2], [[f64; 2]; 3]) {
        let mut tip = [0.0; 2];
        let mut jac = [[0.0; 2]; 3];
        for j in 0..3 {
            let (s, c) = sc[j];
            let l = self.bodies[j].length;
            tip[0] += l * c;
            tip[1] += l * s;
            jac[j] = [-l * s, l * c];
        }
        (tip, jac)
    }

    /// Partial velocities `a_ij` (for j <= i) of each centre of mass.
    #[inline(always)]
    fn partials(&self, sc: &[(f64, f64); 3]) -> [[[f64; 2]; 3]; 3] {
        let mut a = [[[0.0; 2]; 3]; 3];
        for i in 0..3 {
            for j in 0..i {
                let (s, c) = sc[j];
                let l = self.bodies[j].length;
                a[i][j] = [-l * s, l * c];
            }
            let (s, c) = sc[i];
            let w = self.bodies[i].com;
            a[i][i] = rot(c, s, [-w[1], w[0]]);
        }
        a
    }

    /// Mass matrix, velocity-product and gravity terms at absolute angles `phi` and rates
    /// `phid`, given their sines and cosines `sc`.
    #[inline(always)]
    pub(crate) fn dynamics(&self, sc: &[(f64, f64); 3], phid: &[f64; 3]) -> Dynamics {
        let a = self.partials(sc);
        // Centripetal acceleration of each centre: b_i = -sum_{j<i} L_j e_j w_j^2 - R_i c_i w_i^2.
        let mut b = [[0.0; 2]; 3];
        for i in 0..3 {
            let mut acc = [0.0; 2];
            for j in 0..i {
                let (s, c) = sc[j];
                let l = self.bodies[j].length * phid[j] * phid[j];
                acc[0] -= l * c;
                acc[1] -= l * s;
            }
            let (s, c) = sc[i];
            let rc = rot(c, s, self.bodies[i].com);
            let w2 = phid[i] * phid[i];
            acc[0] -= rc[0] * w2;
            acc[1] -= rc[1] * w2;
            b[i] = acc;
        }
        let mut mass = Matrix3::zeros();
        let mut hv = Vector3::zeros();
        let mut gv = Vector3::zeros();
        for i in 0..3 {
            let m = self.bodies[i].mass;
            for j in 0..=i {
                let aij = a[i][j];
                hv[j] += m * (aij[0] * b[i][0] + aij[1] * b[i][1]);
                gv[j] += m * self.gravity * aij[1];
                for k in 0..=j {
                    let aik = a[i][k];
                    mass[(j, k)] += m * (aij[0] * aik[0] + aij[1] * aik[1]);
                }
            }
        }
        for j in 0..3 {
            mass[(j, j)] += self.bodies[j].inertia;
            for k in 0..j {
                mass[(k, j)] = mass[(j, k)];
            }
        }
        Dynamics { mass, velocity_product: hv, gravity: gv }
    }

    /// Joint accelerations from joint torques `tau` (N m, in the sense of increasing `q`)
    /// and generalized external forces `q_ext` in absolute angles, at joint state `q, qd`.
    /// Returns `None` if the mass matrix is not positive definite (never for valid
    /// parameters).
    #[inline(always)]
    pub(crate) fn accelerations(&self, sc: &[(f64, f64); 3], phid: &[f64; 3], tau: &[f64; 3], q_ext: &[f64; 3]) -> Option<[f64; 3]> {
        let d = self.dynamics(sc, phid);
        // Q_phi = T^-T tau = (tau0 + tau1, tau2 - tau1, -tau2).
        let rhs = Vector3::new(
            tau[0] + tau[1] + q_ext[0] - d.velocity_product[0] - d.gravity[0],
            tau[2] - tau[1] + q_ext[1] - d.velocity_product[1] - d.gravity[1],
            -tau[2] + q_ext[2] - d.velocity_product[2] - d.gravity[2],
        );
        let phidd = solve_spd3(&d.mass, &rhs)?;
        Some([phidd[0], phidd[0] - phidd[1], phidd[1] - phidd[2]])
    }

    /// Gravity torques in joint space (what the actuators must supply to hold `q`), N m.
    pub fn gravity_torques(&self, q: &[f64; 3]) -> [f64; 3] {
        let sc = absolute_angles(q).map(|p| p.sin_cos());
        let g = self.dynamics(&sc, &[0.0; 3]).gravity;
        // tau = T^T G.
        [g[0] + g[1] + g[2], -g[1] - g[2], -g[2]]
    }

    /// Joint-space mass matrix `T^T M T`, kg m^2.
    pub fn joint_mass_matrix(&self, q: &[f64; 3]) -> Matrix3<f64> {
        let sc = absolute_angles(q).map(|p| p.sin_cos());
        let m = self.dynamics(&sc, &[0.0; 3]).mass;
        let t = Matrix3::new(1.0, 0.0, 0.0, 1.0, -1.0, 0.0, 1.0, -1.0, -1.0);
        t.transpose() * m * t
    }

    /// Kinetic and potential energy (potential zero at the boom foot height), J.
    pub fn energy(&self, q: &[f64; 3], qd: &[f64; 3]) -> (f64, f64) {
        let phi = absolute_angles(q);
        let phid = absolute_rates(qd);
        let sc = phi.map(|p| p.sin_cos());
        let a = self.partials(&sc);
        let mut ke = 0.0;
        let mut pe = 0.0;
        let mut origin = [0.0; 2];
        for i in 0..3 {
            let mut v = Vector2::zeros();
            for j in 0..=i {
                v += Vector2::new(a[i][j][0], a[i][j][1]) * phid[j];
            }
            let (s, c) = sc[i];
            let rc = rot(c, s, self.bodies[i].com);
            let y = origin[1] + rc[1];
            ke += 0.5 * self.bodies[i].mass * v.norm_squared() + 0.5 * self.bodies[i].inertia * phid[i] * phid[i];
            pe += self.bodies[i].mass * self.gravity * y;
            origin[0] += self.bodies[i].length * c;
            origin[1] += self.bodies[i].length * s;
        }
        (ke, pe)
    }
}
