//! Stage 2, kinematics: piston displacements and rates, absolute link angles and rates.

use super::Kinematics;
use crate::mechanics::{absolute_rates, absolute_sin_cos};
use crate::plant::index::JOINT_RATE;
use crate::plant::model::Model;
use crate::plant::state::N_STATES;

impl Model {
    /// Stage 2, kinematics: piston displacements, their joint-angle Jacobians and rates
    /// (the three cylinder geometries together), absolute link angles and rates.
    #[inline(always)]
    pub(crate) fn kinematics_stage(&self, x: &[f64; N_STATES], sq: &[(f64, f64); 3]) -> Kinematics {
        let qd = [x[JOINT_RATE], x[JOINT_RATE + 1], x[JOINT_RATE + 2]];
        let (l, jac) = self.linkage.piston_geom3(sq);
        let ld = [jac[0] * qd[0], jac[1] * qd[1], jac[2] * qd[2]];
        Kinematics {
            qd,
            l,
            jac,
            ld,
            sc: absolute_sin_cos(sq),
            phid: absolute_rates(&qd),
        }
    }
}
