//! Stage 7, rigid body: joint accelerations of the front with the stuck joints held, and
//! their holding forces.

use super::{Frictions, Kinematics, Outputs};
use crate::plant::events::Holding;
use crate::plant::index::{JOINT_ANGLE, JOINT_RATE};
use crate::plant::model::Model;
use crate::plant::state::N_STATES;

impl Model {
    /// Stage 7, rigid body: joint accelerations of the front under the joint torques and
    /// the generalised soil forces `q_ext`, the stuck joints held at zero acceleration
    /// (written to `dx` with the joint rates); returns, for each stuck joint whose holding
    /// friction force exceeds its breakaway force, the direction it would slide in.
    #[inline(always)]
    pub(crate) fn rigid_body_stage<const DIAG: bool>(
        &self,
        kin: &Kinematics,
        fric: &Frictions,
        q_ext: &[f64; 3],
        dx: &mut [f64; N_STATES],
        out: &mut Outputs,
    ) -> Holding {
        let (qdd, hold) = self
            .front
            .accelerations_held(&kin.sc, &kin.phid, &fric.tau, q_ext, fric.held)
            .unwrap_or(([f64::NAN; 3], [0.0; 3]));
        dx[JOINT_ANGLE..JOINT_ANGLE + 3].copy_from_slice(&kin.qd);
        dx[JOINT_RATE..JOINT_RATE + 3].copy_from_slice(&qdd);
        let mut holding = Holding {
            force: [0.0; 3],
            breakaway: fric.breakaway,
            held: fric.held,
        };
        for (i, (&h, &jac)) in hold.iter().zip(&kin.jac).enumerate() {
            if fric.held[i] {
                // tau_hold = -jac F_hold: the friction force (opposing extension) that holds.
                holding.force[i] = -h / jac;
                if DIAG {
                    out.friction_force[i] = holding.force[i];
                }
            }
        }
        holding
    }
}
