//! Stage 4, chambers: chamber pressure rates and the pistons' pressure forces.

use super::{ChamberFlows, Kinematics};
use crate::lanes::div2;
use crate::plant::index::{HEAD_PRESSURE, ROD_PRESSURE};
use crate::plant::model::Model;
use crate::plant::state::N_STATES;

impl Model {
    /// Stage 4, chambers: pressure rate of each head and rod chamber from its net valve
    /// flow and the piston's displacement flow over its current volume (written to
    /// `dx`); returns the net pressure force on each piston (extending positive), N.
    #[inline(always)]
    pub(crate) fn chambers_stage(
        &self,
        x: &[f64; N_STATES],
        kin: &Kinematics,
        flows: &ChamberFlows,
        dx: &mut [f64; N_STATES],
    ) -> [f64; 3] {
        let c = &self.circuit;
        let mut force = [0.0; 3];
        for (i, cyl) in self.params.actuators.cylinders().iter().enumerate() {
            let pa = x[HEAD_PRESSURE + i];
            let pb = x[ROD_PRESSURE + i];
            let [aa, ab] = self.areas[i];
            let stroke = cyl.stroke_m;
            let lc = kin.l[i].clamp(0.0, stroke);
            let va = cyl.head_dead_volume_m3 + aa * lc;
            let vb = cyl.rod_dead_volume_m3 + ab * (stroke - lc);
            let (na, da) = c.pressure_rate_split(pa, va, flows.head[i] - aa * kin.ld[i]);
            let (nb, db) = c.pressure_rate_split(pb, vb, flows.rod[i] + ab * kin.ld[i]);
            [dx[HEAD_PRESSURE + i], dx[ROD_PRESSURE + i]] = div2([na, nb], [da, db]);
            force[i] = pa * aa - pb * ab;
        }
        force
    }
}
