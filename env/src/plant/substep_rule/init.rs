//! The substep rule's constants, set once from the model: its fixed modes, the bound over
//! all states and the longest substep; the mechanical constants over the joint ranges.

use super::stiffness::CONFLUENCE_OF_LINK;
use super::{Envelope, SubstepRule, OSCILLATOR_STEP_BOUND, RK4_STEP_BOUND};
use crate::linkage::Linkage;
use crate::mechanics::{absolute_sin_cos, Base, RigidFront};
use crate::plant::Plant;

impl Plant {
    /// Sets the constants of the state-dependent substep rule.
    pub(crate) fn init_substep_rule(&mut self) {
        let h = &self.model.params.hydraulics;
        let fixed = self.fixed_modes();
        let mode = |name: &str| fixed.iter().find(|(n, _)| *n == name).map_or(0.0, |m| m.1);
        // The lightly damped mechanical oscillators (the oil columns on the pistons, the
        // base on its track contact) are excited by every command and carry the tip's
        // path: they are resolved to accuracy ([`OSCILLATOR_STEP_BOUND`]), not only kept
        // stable like the damped modes.
        let oscillators = mode("hydraulic spring (oil column)")
            .max(mode("track-ground contact at the tumblers"))
            * (RK4_STEP_BOUND / OSCILLATOR_STEP_BOUND);
        let floor = mode("cylinder seal viscous friction")
            .max(oscillators)
            .max(mode("main spool"))
            .max(mode("holding valve poppets"));
        let stop = mode("end stops");
        let beta = h.bulk_modulus_pa;
        let mut rule = SubstepRule {
            beta,
            c_g: self.model.circuit.max_conductance(1.0),
            d_line: beta / h.pump_line_volume_m3,
            floor,
            stop,
            worst: 0.0,
            h_max: 0.0,
            m_eff: self.rule.m_eff,
            tip_mobility: self.rule.tip_mobility,
            track_mobility: self.rule.track_mobility,
        };
        self.rule = rule;
        // Over all states: each spool in one direction with its stroke in cells, the
        // opening at a cell's outer edge and the bypass at its inner edge (the one grows,
        // the other shrinks with |x|), every chamber at its dead volume, every relief and
        // make-up open.
        let dead = self
            .model
            .params
            .actuators
            .cylinders()
            .map(|c| [beta / c.head_dead_volume_m3, beta / c.rod_dead_volume_m3]);
        let edges = [0.0, 0.2, 0.4, 0.6, 0.8, 1.0];
        let cells = edges.len() - 1;
        let mut worst: f64 = 0.0;
        for combo in 0..(2 * cells).pow(3) {
            let pick = |i: usize| (combo / (2 * cells).pow(i as u32)) % (2 * cells);
            let mut e = Envelope {
                opening: [0.0; 3],
                dirs: [[false; 2]; 3],
                bypass_x: [0.0; 3],
                conf_bypass_x: [0.0; 2],
                d: dead,
                relief: [[true; 2]; 3],
                makeup: [[true; 2]; 3],
                main_relief: [true; 2],
                stop: true,
                air: [0.0; 8],
            };
            for (i, conf) in CONFLUENCE_OF_LINK.into_iter().enumerate() {
                let (cell, dir) = (pick(i) % cells, pick(i) / cells);
                e.opening[i] = self.model.prep.valves[i].opening(edges[cell + 1]);
                e.bypass_x[i] = edges[cell];
                e.dirs[i][dir] = true;
                if let Some(k) = conf {
                    e.conf_bypass_x[k] = if dir == 1 { edges[cell] } else { 0.0 };
                }
            }
            worst = worst.max(self.envelope_bound(&e));
        }
        rule.worst = worst;
        // The longest substep any state can get: at the least stiffness of the pressure
        // network (every spool at neutral, chambers at their largest volumes, no relief);
        // bounded below by the fixed modes.
        let largest = self.model.params.actuators.cylinders().map(|c| {
            let [aa, ab] = [c.head_area(), c.rod_area()];
            [
                beta / (c.head_dead_volume_m3 + aa * c.stroke_m),
                beta / (c.rod_dead_volume_m3 + ab * c.stroke_m),
            ]
        });
        let calm = Envelope {
            opening: [0.0; 3],
            dirs: [[false; 2]; 3],
            bypass_x: [1.0; 3],
            conf_bypass_x: [1.0; 2],
            d: largest,
            relief: [[false; 2]; 3],
            makeup: [[false; 2]; 3],
            main_relief: [false; 2],
            stop: false,
            air: [0.0; 8],
        };
        rule.h_max = (RK4_STEP_BOUND / self.envelope_bound(&calm)).min(self.control_period());
        self.rule = rule;
    }
}

/// The coupled mass matrix's inverse in `(z, theta, q)` at joint angles `q`, the base
/// level (`None` if it is singular).
fn coupled_inverse(
    front: &RigidFront,
    base: &Base,
    q: &[f64; 3],
) -> Option<nalgebra::SMatrix<f64, 5, 5>> {
    front.coupled_mass_matrix(base, q, 0.0).try_inverse()
}

/// The 7^3 grid of postures over the joint ranges the mechanical constants are taken on.
fn posture_grid(linkage: &Linkage) -> Vec<[f64; 3]> {
    let r = [0, 1, 2].map(|i| linkage.joint_range(i));
    let n = 6;
    let f = |i: usize, t: usize| r[i][0] + (r[i][1] - r[i][0]) * t as f64 / n as f64;
    let mut v = Vec::with_capacity(343);
    for a in 0..=n {
        for b in 0..=n {
            for k in 0..=n {
                v.push([f(0, a), f(1, b), f(2, k)]);
            }
        }
    }
    v
}

/// The smallest effective piston mass of each cylinder over a grid of postures, kg (for
/// the mechanical modes of [`Plant::stiffness_report`]); with the base free, of the
/// coupled system (the base's heave and pitch make a piston lighter).
pub(crate) fn smallest_piston_masses(
    front: &RigidFront,
    linkage: &Linkage,
    base: Option<&Base>,
) -> [f64; 3] {
    let mut m_eff = [f64::INFINITY; 3];
    for q in posture_grid(linkage) {
        // The joint block of the inverse mass matrix.
        let minv: Option<[f64; 3]> = match base {
            None => front
                .joint_mass_matrix(&q)
                .try_inverse()
                .map(|m| [m[(0, 0)], m[(1, 1)], m[(2, 2)]]),
            Some(b) => coupled_inverse(front, b, &q).map(|m| [m[(2, 2)], m[(3, 3)], m[(4, 4)]]),
        };
        let Some(minv) = minv else {
            continue;
        };
        for i in 0..3 {
            let (_, j) = linkage.piston_geom(i, q[i]).unwrap_or((0.0, 1.0));
            m_eff[i] = m_eff[i].min(1.0 / (j * j * minv[i]));
        }
    }
    m_eff
}

/// The largest tip mobility `trace(J M^-1 J^T)` of the front (J the tip Jacobian and M
/// the mass matrix, both in absolute angles; with the base free, both in `(z, theta, q)`
/// of the coupled system) over a grid of postures, times 1.25 for the postures between
/// the grid points (estimated: the trace varies by less than 10 % between neighbouring
/// points of the 7^3 grid), 1/kg. It bounds the largest eigenvalue of the mobility, so
/// `c * mobility` bounds the rate of a contact damping `c` (N s/m) at the tip, and `k *
/// mobility` the square of a contact stiffness `k`'s.
pub(crate) fn largest_tip_mobility(
    front: &RigidFront,
    linkage: &Linkage,
    base: Option<&Base>,
) -> f64 {
    let mut worst: f64 = 0.0;
    for q in posture_grid(linkage) {
        let sc = absolute_sin_cos(&q.map(f64::sin_cos));
        let (tip, jac) = front.tip_jacobian(&sc);
        let tr = match base {
            None => {
                let Some(minv) = front.dynamics(&sc, &[0.0; 3]).mass.try_inverse() else {
                    continue;
                };
                let mut tr = 0.0;
                for (j, jj) in jac.iter().enumerate() {
                    for (l, jl) in jac.iter().enumerate() {
                        tr += minv[(j, l)] * (jj[0] * jl[0] + jj[1] * jl[1]);
                    }
                }
                tr
            }
            Some(b) => {
                let Some(minv) = coupled_inverse(front, b, &q) else {
                    continue;
                };
                // Columns: z, theta, then the joint angles (`J_phi T`).
                let r = [tip[0] - b.p_ref[0], tip[1] - b.p_ref[1]];
                let cols = [
                    [0.0, 1.0],
                    [-r[1], r[0]],
                    [
                        jac[0][0] + jac[1][0] + jac[2][0],
                        jac[0][1] + jac[1][1] + jac[2][1],
                    ],
                    [-jac[1][0] - jac[2][0], -jac[1][1] - jac[2][1]],
                    [-jac[2][0], -jac[2][1]],
                ];
                mobility(&minv, &cols)
            }
        };
        worst = worst.max(tr);
    }
    1.25 * worst
}

/// The largest mobility of the two tumbler contacts together, `trace(J M^-1 J^T)` with
/// the rows `d y_k / d(z, theta, q) = (1, x_k, 0, 0, 0)`, over the grid of postures,
/// times 1.25 as [`largest_tip_mobility`], 1/kg; 0 with the base fixed. `k *
/// mobility` bounds the square of the track contact's stiffest mode, `c * mobility` its
/// damping's rate.
pub(crate) fn largest_track_mobility(
    front: &RigidFront,
    linkage: &Linkage,
    base: Option<&Base>,
) -> f64 {
    let Some(b) = base else {
        return 0.0;
    };
    let mut worst: f64 = 0.0;
    for q in posture_grid(linkage) {
        let Some(minv) = coupled_inverse(front, b, &q) else {
            continue;
        };
        let tr: f64 = b
            .tumbler
            .iter()
            .map(|x| minv[(0, 0)] + 2.0 * x * minv[(0, 1)] + x * x * minv[(1, 1)])
            .sum();
        worst = worst.max(tr);
    }
    1.25 * worst
}

/// `trace(J M^-1 J^T)` for the 2-row Jacobian with the given columns.
fn mobility(minv: &nalgebra::SMatrix<f64, 5, 5>, cols: &[[f64; 2]; 5]) -> f64 {
    let mut tr = 0.0;
    for j in 0..5 {
        for l in 0..5 {
            tr += minv[(j, l)] * (cols[j][0] * cols[l][0] + cols[j][1] * cols[l][1]);
        }
    }
    tr
}
