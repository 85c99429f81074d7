//! Stage 3b, confluence (production circuit only): the boom 2 and arm 2 sections that
//! join the second pump's flow into the head sides, and the boom and arm regeneration
//! passages.

use super::valves::Ports;
use super::{ChamberFlows, Outputs};
use crate::lanes::root4_div2;
use crate::params::topology::{Chamber, Confluence, Regeneration, EXTEND, LAYOUT, RETRACT};
use crate::plant::model::Model;

/// The layout's confluence sections and regeneration passages, in the shape this stage
/// is written for (checked at compile time): slot 0 a confluence section and a
/// regeneration passage on the two motions of one link (boom up: boom 2 into the head;
/// boom down: head to rod), slot 1 a confluence section and a regeneration passage on
/// the same extending motion of another link (arm in: arm 2 into the head, rod to head),
/// whose feed slot 0's motion closes (boom priority).
const C0: Confluence = LAYOUT.confluence_at(0);
/// Slot 1's confluence section (arm 2).
const C1: Confluence = LAYOUT.confluence_at(1);
/// Slot 0's regeneration passage (boom down).
const R0: Regeneration = LAYOUT.regeneration_at(0);
/// Slot 1's regeneration passage (arm in).
const R1: Regeneration = LAYOUT.regeneration_at(1);
const _: () = {
    assert!(C0.on.dir == EXTEND && C1.on.dir == EXTEND);
    assert!(R0.on.link == C0.on.link && R0.on.dir == RETRACT);
    assert!(R1.on.link == C1.on.link && R1.on.dir == EXTEND);
    assert!(C0.on.link != C1.on.link && C0.priority.is_none());
    match C1.priority {
        Some(m) => assert!(m.link == C0.on.link && m.dir == C0.on.dir),
        None => panic!("the stage closes slot 1's feed with slot 0's motion"),
    }
};
/// The holding valve slots on the chambers the regeneration passages leave, if any.
const REGEN_HOLDING: [Option<usize>; 2] = [
    LAYOUT.holding_on(R0.on.link, Chamber::emptied(R0.on.dir)),
    LAYOUT.holding_on(R1.on.link, Chamber::emptied(R1.on.dir)),
];

impl Model {
    /// Stage 3b, confluence: in the production circuit, the confluence sections' flows
    /// into the boom's and arm's head sides and the regeneration flows between head and
    /// rod, at the main spools' openings `f`; added to the chamber flows `flows` and to
    /// the pump lines' deliveries `supply`.
    #[inline(always)]
    pub(crate) fn confluence_stage<const DIAG: bool>(
        &self,
        ports: &Ports,
        f: &[f64; 3],
        flows: &mut ChamberFlows,
        supply: &mut [f64; 2],
        out: &mut Outputs,
    ) {
        let h = &self.params.hydraulics;
        let c = &self.circuit;
        let paths = &self.prep.paths;
        let Ports {
            p_pump,
            xs,
            pa,
            pb,
            holding,
        } = *ports;
        let hv = &self.prep.holding;
        // A regeneration passage leaves its chamber through that chamber's holding valve
        // (boom head, arm rod) where one is fitted: its poppet in series, nothing while
        // it is closed.
        let regen = |slot: Option<usize>, a: f64, fixed: f64, dp: f64| match slot {
            Some(k) if hv[k].enabled => {
                if holding[k] > 0.0 {
                    c.notch_series_split(
                        a,
                        hv[k].inv_regeneration2 + hv[k].inv_area2(holding[k]),
                        dp,
                    )
                } else {
                    (0.0, 1.0)
                }
            }
            _ => c.series_orifice_split(a, fixed, dp),
        };
        let (boom, arm) = (C0.on.link, C1.on.link);
        // Boom: up, boom 2 joins from its pump (pump 2; load-checked); down, the head
        // side regenerates into the rod side through the spool's check. Arm in: arm 2
        // joins from its pump (pump 1), cut by boom-up pilot (boom priority), and the rod
        // side regenerates into the head side.
        let [b2, a2] = paths.confluence_shapes;
        let boom_up = xs[boom] > 0.0;
        let (n_b, d_b) = if boom_up {
            c.series_orifice_split(
                b2.v.meter_in_area_m2 * f[boom],
                paths.confluence[0],
                p_pump[C0.pump] - pa[boom],
            )
        } else {
            regen(
                REGEN_HOLDING[0],
                h.regeneration.area_m2(0) * f[boom],
                paths.regeneration[0],
                pa[boom] - pb[boom],
            )
        };
        let arm_in = if xs[arm] > 0.0 { f[arm] } else { 0.0 };
        let priority = 1.0 - h.confluence.boom_priority * if boom_up { f[boom] } else { 0.0 };
        let (n_a, d_a) = c.series_orifice_split(
            a2.v.meter_in_area_m2 * arm_in * priority,
            paths.confluence[1],
            p_pump[C1.pump] - pa[arm],
        );
        let (n_r, d_r) = regen(
            REGEN_HOLDING[1],
            h.regeneration.area_m2(1) * arm_in,
            paths.regeneration[1],
            pb[arm] - pa[arm],
        );
        let [q_b, q_a] = root4_div2([n_b, n_a], [d_b, d_a]);
        let q_r = (n_r / d_r.sqrt().sqrt()).max(0.0);
        let (q_b, q_a) = (q_b.max(0.0), q_a.max(0.0));
        if boom_up {
            flows.head[boom] += q_b;
            supply[C0.pump] += q_b;
            if DIAG {
                out.valve_supply_flow[boom] += q_b;
            }
        } else {
            flows.head[boom] -= q_b;
            flows.rod[boom] += q_b;
        }
        flows.head[arm] += q_a + q_r;
        flows.rod[arm] -= q_r;
        supply[C1.pump] += q_a;
        if DIAG {
            out.valve_supply_flow[arm] += q_a;
        }
    }
}
