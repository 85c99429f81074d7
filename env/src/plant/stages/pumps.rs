//! Stage 3c, pumps: the open-centre bypass chain of each pump in series with its
//! negative-control orifice; the pump line pressure and swash-plate rates under negative
//! flow control and total horsepower control.

use super::valves::Ports;
use super::Outputs;
use crate::hydraulics::Circuit;
use crate::lanes::{div2, root4_div2};
use crate::params::topology::{EXTEND, LAYOUT};
use crate::plant::index::{PUMP_DISPLACEMENT, PUMP_PRESSURE};
use crate::plant::model::Model;
use crate::plant::state::N_STATES;

/// The main spools in pump 1's open-centre chain (boom 1, bucket) and in pump 2's (arm 1),
/// in link order ([`crate::params::Topology::main_chain`]; the chains' lengths are those
/// of the formula below, checked at compile time).
const MAIN_CHAIN: ([usize; 2], [usize; 1]) = (LAYOUT.main_chain(0), LAYOUT.main_chain(1));
/// The confluence slots in pump 1's chain (arm 2) and in pump 2's (boom 2).
const CONFLUENCE_CHAIN: ([usize; 1], [usize; 1]) =
    (LAYOUT.confluence_chain(0), LAYOUT.confluence_chain(1));
/// The link whose extending motion shifts each confluence section (boom 2, arm 2).
const CONFLUENCE_LINK: [usize; 2] = {
    let [c0, c1] = [LAYOUT.confluence_at(0), LAYOUT.confluence_at(1)];
    assert!(c0.on.dir == EXTEND && c1.on.dir == EXTEND);
    [c0.on.link, c1.on.link]
};

impl Model {
    /// The open-centre chains at the spool positions in `ports`: each pump line's `sum 1 / A^2` of the
    /// bypass lands in series, 1/m^4 (infinite once one closes).
    #[inline(always)]
    pub(crate) fn open_centre_chains(&self, ports: &Ports) -> [f64; 2] {
        let shapes = &self.prep.valves;
        let paths = &self.prep.paths;
        let xs = ports.xs;
        // Open-centre chains: each pump line's `sum 1 / A^2` (infinite once one closes).
        // Pump 1: boom 1, bucket (and arm 2); pump 2: arm 1 (and boom 2). Over a common
        // denominator, one division per pump: `1/a^2 + 1/b^2 + 1/c^2 =
        // (b^2 c^2 + a^2 c^2 + a^2 b^2) / (a^2 b^2 c^2)`. A confluence section shifts
        // with its extending motion only. The sections of each chain are the layout's
        // ([`MAIN_CHAIN`], [`CONFLUENCE_CHAIN`]).
        let sq = |a: f64| a * a;
        let main = |i: usize| sq(shapes[i].bypass_area(xs[i]));
        let ([ia, ib], [id]) = MAIN_CHAIN;
        let (a, b, d) = (main(ia), main(ib), main(id));
        let (num_bp, den_bp) = if paths.production {
            let conf = |k: usize| {
                sq(paths.confluence_shapes[k].bypass_area(xs[CONFLUENCE_LINK[k]].max(0.0)))
            };
            let ([kc], [ke]) = CONFLUENCE_CHAIN;
            let (c, e) = (conf(kc), conf(ke));
            ([b * c + a * c + a * b, d + e], [a * b * c, d * e])
        } else {
            ([a + b, 1.0], [a * b, d])
        };
        let inv_bp = div2(num_bp, den_bp);
        [0, 1].map(|j| {
            if den_bp[j] == 0.0 {
                f64::INFINITY
            } else {
                inv_bp[j]
            }
        })
    }

    /// Stage 3c, pumps: the centre bypass chains (`bypass_inv`, [`Self::open_centre_chains`])
    /// in series with the negative-control orifices, the pump line pressure rates from
    /// the pump flows less the bypass, the valves' deliveries `supply` and the main
    /// reliefs, and the swash-plate rates under negative flow control and total
    /// horsepower control (written to `dx`).
    #[inline(always)]
    pub(crate) fn pumps_stage<const DIAG: bool>(
        &self,
        x: &[f64; N_STATES],
        ports: &Ports,
        bypass_inv: &[f64; 2],
        supply: &[f64; 2],
        dx: &mut [f64; N_STATES],
        out: &mut Outputs,
    ) {
        let h = &self.params.hydraulics;
        let c = &self.circuit;
        let p_pump = ports.p_pump;
        // Centre bypass in series with the negative-control orifice (`Circuit::bypass`).
        let inv_nc = c.negative_control_inv_area2();
        let (n0, d0) = c.inverse_area_orifice_split(bypass_inv[0] + inv_nc, p_pump[0]);
        let (n1, d1) = c.inverse_area_orifice_split(bypass_inv[1] + inv_nc, p_pump[1]);
        let q_series = root4_div2([n0, n1], [d0, d1]);
        let mut num = [0.0; 2];
        let mut den = [0.0; 2];
        let p_sum = p_pump[0] + p_pump[1];
        for j in 0..2 {
            let pp = p_pump[j];
            let (q_bp, p_nc) = c.bypass_finish(q_series[j], bypass_inv[j], pp);
            let eps = x[PUMP_DISPLACEMENT + j];
            let q_pump = eps * h.pump_max_flow_m3ps;
            let q_relief = Circuit::relief(&h.main_relief, pp);
            (num[j], den[j]) = c.pressure_rate_split(
                pp,
                h.pump_line_volume_m3,
                q_pump - q_bp - supply[j] - q_relief,
            );
            dx[PUMP_DISPLACEMENT + j] = (c.pump_target(p_nc, p_sum) - eps) * self.prep.inv_pump_tau;
            if DIAG {
                out.pump_flow[j] = q_pump;
                out.bypass_flow[j] = q_bp;
                out.relief_flow[j] = q_relief;
                out.negative_control_pressure[j] = p_nc;
            }
        }
        [dx[PUMP_PRESSURE], dx[PUMP_PRESSURE + 1]] = div2(num, den);
    }
}
