//! Stage 1, pilot: EPPR pressure lag and the spring-centred main spools.

use crate::plant::index::{PILOT_PRESSURE, SPOOL_POSITION, SPOOL_VELOCITY};
use crate::plant::model::Model;
use crate::plant::state::N_STATES;

impl Model {
    /// Stage 1, pilot: EPPR pressure lag towards the command and the spring-centred main
    /// spool driven by the pilot pressure (second order); writes their rates to `dx`.
    #[inline(always)]
    pub(crate) fn pilot_stage(&self, x: &[f64; N_STATES], u: &[f64; 3], dx: &mut [f64; N_STATES]) {
        let k = &self.prep;
        for i in 0..3 {
            let p = x[PILOT_PRESSURE + i];
            dx[PILOT_PRESSURE + i] = (u[i] - p) * k.inv_eppr_tau;
            let xs = x[SPOOL_POSITION + i];
            let vs = x[SPOOL_VELOCITY + i];
            dx[SPOOL_POSITION + i] = vs;
            dx[SPOOL_VELOCITY + i] = k.spool_w2 * (p - xs) - k.spool_2zw * vs;
        }
    }
}
