//! Stage 5, forces: seal and pin friction of the sliding cylinders and the end stops,
//! mapped to joint torques.

use super::{Frictions, Kinematics, Outputs};
use crate::friction::{self, Mode};
use crate::lanes::div2;
use crate::plant::model::Model;

impl Model {
    /// Stage 5, friction and end stops: friction of the sliding cylinders (Stribeck
    /// curve, viscous and pin friction in their mode's direction, [`friction`]) and the
    /// end-of-stroke stops, added to the pressure forces `force` and mapped to joint
    /// torques. A stuck cylinder's friction is the constraint force of the rigid-body
    /// stage; its breakaway force is returned with the torques.
    #[inline(always)]
    pub(crate) fn friction_and_stops_stage<const DIAG: bool>(
        &self,
        kin: &Kinematics,
        force: &[f64; 3],
        modes: &[Mode; 3],
        out: &mut Outputs,
    ) -> Frictions {
        let k = &self.prep;
        let (l, ld, jac) = (&kin.l, &kin.ld, &kin.jac);
        let act = &self.params.actuators;
        let fric_on = self.params.switches.friction;
        let held = if fric_on {
            modes.map(Mode::is_stuck)
        } else {
            [false; 3]
        };
        let mut tau = [0.0; 3];
        let mut breakaway = [0.0; 3];
        let mut ff = [0.0; 3];
        if fric_on {
            // One division per cylinder: a held cylinder needs its pin friction
            // `mu r n |F| / |dl/dq|` (for its breakaway force), a sliding one the Stribeck
            // term plus the pin friction over a common denominator,
            // `((F_s - F_c) |dl/dq| + mu r n |F| (1 + r^2)) / ((1 + r^2) |dl/dq|)`
            // (the law of [`friction::sliding_force`]).
            let mut num = [0.0; 3];
            let mut den = [0.0; 3];
            for i in 0..3 {
                let fr = &k.friction[i];
                let pin_num = fr.pin_lever_m * force[i].abs();
                let ajac = jac[i].abs();
                if held[i] {
                    (num[i], den[i]) = (pin_num, ajac);
                } else {
                    let r = ld[i] * fr.inv_stribeck;
                    let r2p1 = 1.0 + r * r;
                    (num[i], den[i]) = (fr.stribeck_excess_n * ajac + pin_num * r2p1, r2p1 * ajac);
                }
            }
            let [v0, v1] = div2([num[0], num[1]], [den[0], den[1]]);
            let v = [v0, v1, num[2] / den[2]];
            for i in 0..3 {
                let fr = &k.friction[i];
                if held[i] {
                    breakaway[i] = friction::breakaway(fr, v[i]);
                } else {
                    ff[i] = modes[i].direction() * (fr.coulomb_n + v[i]) + fr.viscous_nspm * ld[i];
                }
                if DIAG {
                    out.breakaway_force[i] =
                        friction::breakaway(fr, fr.pin_force(force[i], jac[i]));
                }
            }
        }
        for (i, cyl) in act.cylinders().iter().enumerate() {
            let mut f = force[i];
            if fric_on && !held[i] {
                f -= ff[i];
                if DIAG {
                    out.friction_force[i] = ff[i];
                }
            }
            if self.params.switches.end_stops {
                let k = act.end_stop_stiffness_npm;
                let c = act.end_stop_damping_nspm;
                let stroke = cyl.stroke_m;
                let fs = if l[i] < 0.0 {
                    (-k * l[i] - c * ld[i]).max(0.0)
                } else if l[i] > stroke {
                    -(k * (l[i] - stroke) + c * ld[i]).max(0.0)
                } else {
                    0.0
                };
                f += fs;
                if DIAG {
                    out.end_stop_force[i] = fs;
                }
            }
            tau[i] = jac[i] * f;
        }
        Frictions {
            tau,
            held,
            breakaway,
        }
    }
}
