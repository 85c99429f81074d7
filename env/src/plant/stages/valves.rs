//! Stage 3a, valves: flows through each main valve's metering notches (with land
//! leakage, lines and return line in series, and the holding valve's poppet on the
//! guarded chamber's outflow), the port reliefs and make-up checks.

use super::{ChamberFlows, Outputs};
use crate::hydraulics::Circuit;
use crate::lanes::root4_div2;
use crate::params::topology::{Chamber, Holding, EXTEND, LAYOUT};
use crate::params::PUMP_OF_LINK;
use crate::plant::index::{
    HEAD_PRESSURE, HOLDING_VALVE, PUMP_PRESSURE, ROD_PRESSURE, SPOOL_POSITION,
};
use crate::plant::model::Model;
use crate::plant::state::N_STATES;

/// The pressures and spool positions that the circuit's stages (valves, confluence,
/// pumps) read, loaded from the state once.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Ports {
    /// Pump line pressures, Pa gauge.
    pub(crate) p_pump: [f64; 2],
    /// Main spool positions, 1.
    pub(crate) xs: [f64; 3],
    /// Head-side pressures, Pa gauge.
    pub(crate) pa: [f64; 3],
    /// Rod-side pressures, Pa gauge.
    pub(crate) pb: [f64; 3],
    /// Poppet openings of the holding valves (the layout's slots: boom, arm), 1.
    pub(crate) holding: [f64; 2],
}

impl Ports {
    /// Loads them from the state `x`.
    #[inline(always)]
    pub(crate) fn of(x: &[f64; N_STATES]) -> Self {
        let p_pump = [x[PUMP_PRESSURE], x[PUMP_PRESSURE + 1]];
        let xs = [
            x[SPOOL_POSITION],
            x[SPOOL_POSITION + 1],
            x[SPOOL_POSITION + 2],
        ];
        let pa = [x[HEAD_PRESSURE], x[HEAD_PRESSURE + 1], x[HEAD_PRESSURE + 2]];
        let pb = [x[ROD_PRESSURE], x[ROD_PRESSURE + 1], x[ROD_PRESSURE + 2]];
        let holding = [x[HOLDING_VALVE], x[HOLDING_VALVE + 1]];
        Self {
            p_pump,
            xs,
            pa,
            pb,
            holding,
        }
    }
}

/// The layout's holding valves (slots: boom head, arm rod).
const HOLDING: [Holding; 2] = [LAYOUT.holding_at(0), LAYOUT.holding_at(1)];
const _: () = assert!(
    HOLDING[0].link != HOLDING[1].link,
    "the valve stage guards one chamber of a link"
);

/// The holding valve slot guarding one of link `i`'s chambers, if any.
#[inline(always)]
fn guarded(i: usize) -> Option<usize> {
    if i == HOLDING[0].link {
        Some(0)
    } else if i == HOLDING[1].link {
        Some(1)
    } else {
        None
    }
}

/// Whether the chamber of link `i` that a holding valve guards is the rod side.
#[inline(always)]
fn guards_rod(i: usize) -> bool {
    let rod = |h: Holding| i == h.link && matches!(h.chamber, Chamber::Rod);
    rod(HOLDING[0]) || rod(HOLDING[1])
}

/// The link whose restricted return notch the regeneration cut valve opens: the stage
/// reads its extend side and its head pressure (the chamber an extension fills).
const CUT_LINK: usize = {
    let m = LAYOUT
        .regeneration_cut
        .expect("the layout has the cut valve");
    assert!(
        m.dir == EXTEND,
        "the cut valve opens the extend side's restricted notch"
    );
    m.link
};

impl Model {
    /// The metering shape `s^n` of each main spool at the positions in `ports`
    /// ([`crate::hydraulics::ValveShape::opening`]), shared by the valves and the
    /// confluence sections.
    #[inline(always)]
    pub(crate) fn openings(&self, ports: &Ports) -> [f64; 3] {
        let shapes = &self.prep.valves;
        let xs = ports.xs;
        [
            shapes[0].opening(xs[0]),
            shapes[1].opening(xs[1]),
            shapes[2].opening(xs[2]),
        ]
    }

    /// Stage 3a, valves: flows through each main valve's metering notches at the
    /// openings `f` (with land leakage, lines and return line in series), the port
    /// reliefs and make-up checks, into or out of each chamber (added to `flows`); and the
    /// flow each pump line delivers into the valves (pump 1, pump 2, added to `supply`),
    /// m^3/s.
    ///
    /// A fitted holding valve (the layout's: boom head side, arm rod side) is a check
    /// towards its chamber: the chamber's outflow meets its poppet, of area `A_open o`
    /// at the opening `o`, in series with the meter-out notch and the lines (nothing
    /// while it is closed), and the lands' leakage out of the chamber is cut to
    /// [`HoldingShape::leak_factor`](crate::hydraulics::HoldingShape::leak_factor) of
    /// it (the closed seat in series with the lands).
    #[inline(always)]
    pub(crate) fn valves_stage<const DIAG: bool>(
        &self,
        ports: &Ports,
        f: &[f64; 3],
        flows: &mut ChamberFlows,
        supply: &mut [f64; 2],
        out: &mut Outputs,
    ) {
        let h = &self.params.hydraulics;
        let c = &self.circuit;
        let shapes = &self.prep.valves;
        let paths = &self.prep.paths;
        let Ports {
            p_pump,
            xs,
            pa,
            pb,
            holding,
        } = *ports;
        for i in 0..3 {
            let v = &shapes[i].v;
            let pump = PUMP_OF_LINK[i];
            let pp = p_pump[pump];
            // Metering (`metering_areas`): meter-in notch in series with the parallel
            // feed and the line to the chamber, meter-out in series with the line from
            // the chamber and the return line; P->A and B->T when extending.
            let extend = xs[i] > 0.0;
            let (p_in, p_out) = if extend {
                (pa[i], pb[i])
            } else {
                (pb[i], pa[i])
            };
            let mut a_out = v.meter_out_area_m2 * f[i];
            if extend {
                // Restricted return notch when extending (the arm's arm in); in the
                // production circuit the arm regeneration cut valve opens it with the
                // head pressure.
                let r = v.extend_meter_out_fraction;
                a_out *= if paths.production && i == CUT_LINK {
                    let open = ((pa[i] - h.regeneration.arm_cut_pa) * paths.inv_arm_cut_span)
                        .clamp(0.0, 1.0);
                    r + (1.0 - r) * open
                } else {
                    r
                };
            }
            let (n_in, d_in) = c.series_orifice_split(
                v.meter_in_area_m2 * f[i],
                paths.meter_in[i][extend as usize],
                pp - p_in,
            );
            // The holding valve guarding one of this link's chambers (boom head, arm
            // rod), if fitted: (its constants, its opening, whether its chamber is the
            // meter-out side now).
            let guard = match guarded(i) {
                Some(k) if self.prep.holding[k].enabled => {
                    Some((&self.prep.holding[k], holding[k], extend == guards_rod(i)))
                }
                _ => None,
            };
            let (n_out, d_out) = match guard {
                Some((hv, o, true)) => {
                    if o > 0.0 {
                        c.notch_series_split(a_out, hv.inv_meter_out2 + hv.inv_area2(o), p_out)
                    } else {
                        (0.0, 1.0)
                    }
                }
                _ => c.series_orifice_split(a_out, paths.meter_out[i][extend as usize], p_out),
            };
            let [q_in, q_out] = root4_div2([n_in, n_out], [d_in, d_out]);
            // Load-check valve: no back-flow from the cylinder into the pump line.
            let q_in = q_in.max(0.0);
            let (q_pa, q_pb, q_at, q_bt) = if extend {
                (q_in, 0.0, 0.0, q_out)
            } else {
                (0.0, q_in, q_out, 0.0)
            };
            let leak = v.leakage_m3pspa;
            // The lands' leakage of each side; out of a guarded chamber (its pressure
            // above the mean of the pump's and tank's) through the closed seat.
            let (mut leak_a, mut leak_b) = (leak, leak);
            if let Some((hv, o, _)) = guard {
                if guards_rod(i) {
                    if 2.0 * pb[i] > pp {
                        leak_b *= hv.leak_factor(o);
                    }
                } else if 2.0 * pa[i] > pp {
                    leak_a *= hv.leak_factor(o);
                }
            }
            let q_pa = q_pa + leak_a * (pp - pa[i]);
            let q_pb = q_pb + leak_b * (pp - pb[i]);
            let q_at = q_at + leak_a * pa[i];
            let q_bt = q_bt + leak_b * pb[i];
            let relief_a =
                Circuit::relief(&h.port_relief, pa[i]) - Circuit::relief(&h.makeup, -pa[i]);
            let relief_b =
                Circuit::relief(&h.port_relief, pb[i]) - Circuit::relief(&h.makeup, -pb[i]);
            flows.head[i] = q_pa - q_at - relief_a;
            flows.rod[i] = q_pb - q_bt - relief_b;
            supply[pump] += q_pa + q_pb;
            if DIAG {
                out.valve_supply_flow[i] = q_pa + q_pb;
            }
        }
    }
}
