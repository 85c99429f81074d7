//! Stage 1, pilot: EPPR pressure lag and the spring-centred main spools, each with its
//! hysteresis, and the holding valves' poppets opened by the lowering pilot.

use crate::hydraulics::{hysteresis_band, play};
use crate::params::topology::{EXTEND, LAYOUT};
use crate::plant::index::{HOLDING_VALVE, PILOT_PRESSURE, SPOOL_POSITION, SPOOL_VELOCITY};
use crate::plant::model::Model;
use crate::plant::state::N_STATES;

/// The pilot that opens each holding valve slot of the layout (boom, arm): its link, and
/// the sign of its command (boom down is a retracting, negative, command; arm in an
/// extending, positive, one): that of the motion metering out of the guarded chamber.
pub(crate) const HOLDING_PILOT: [(usize, f64); 2] = [holding_pilot(0), holding_pilot(1)];

/// [`HOLDING_PILOT`] of slot `k`.
const fn holding_pilot(k: usize) -> (usize, f64) {
    let m = LAYOUT.holding_at(k).opened_by();
    (m.link, if m.dir == EXTEND { 1.0 } else { -1.0 })
}

impl Model {
    /// Stage 1, pilot: EPPR pressure lag towards the command and the spring-centred main
    /// spool driven by the pilot pressure (second order), each through the play law of
    /// its hysteresis ([`play`], half-width [`hysteresis_band`]: EPPR pressure against
    /// command, spool position against pilot pressure); and each fitted holding valve's
    /// poppet opening, first order towards the target that its lowering pilot sets.
    /// Writes their rates to `dx`.
    #[inline(always)]
    pub(crate) fn pilot_stage(&self, x: &[f64; N_STATES], u: &[f64; 3], dx: &mut [f64; N_STATES]) {
        let k = &self.prep;
        for i in 0..3 {
            let p = x[PILOT_PRESSURE + i];
            let b_eppr = hysteresis_band(k.eppr_half, u[i]);
            dx[PILOT_PRESSURE + i] = play(u[i] - p, b_eppr) * k.inv_eppr_tau;
            let xs = x[SPOOL_POSITION + i];
            let vs = x[SPOOL_VELOCITY + i];
            let b_spool = hysteresis_band(k.spool_half, p);
            dx[SPOOL_POSITION + i] = vs;
            dx[SPOOL_VELOCITY + i] = k.spool_w2 * play(p - xs, b_spool) - k.spool_2zw * vs;
        }
        for (j, hv) in k.holding.iter().enumerate() {
            if hv.enabled {
                let (link, sign) = HOLDING_PILOT[j];
                let pilot = (sign * x[PILOT_PRESSURE + link]).max(0.0);
                let o = x[HOLDING_VALVE + j];
                dx[HOLDING_VALVE + j] = (hv.target(pilot) - o) * hv.inv_tau;
            }
        }
    }
}
