//! Gershgorin's bound on the pressure network's stiffest mode over an envelope of
//! states.

use crate::lanes::sqrt2;
use crate::params::{ARM, BOOM, PUMP_OF_LINK};
use crate::plant::Plant;

/// What the states within one substep can reach, for the substep rule
/// ([`Plant::envelope_bound`]).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Envelope {
    /// Largest metering opening of each spool ([`ValveShape::opening`]).
    pub(crate) opening: [f64; 3],
    /// Directions each spool can meter in, `[retract, extend]`.
    pub(crate) dirs: [[bool; 2]; 3],
    /// Smallest spool displacement |x| of each (the widest bypass).
    pub(crate) bypass_x: [f64; 3],
    /// Smallest extending displacement `max(x, 0)` of boom and arm (the widest bypass of
    /// their confluence sections, which shift on boom up and arm in only).
    pub(crate) conf_bypass_x: [f64; 2],
    /// `beta / V` at the smallest volume of each link's head and rod chamber, Pa/m^3.
    pub(crate) d: [[f64; 2]; 3],
    /// Port reliefs that can be open (head, rod).
    pub(crate) relief: [[bool; 2]; 3],
    /// Make-up checks that can be open (head, rod).
    pub(crate) makeup: [[bool; 2]; 3],
    /// Main reliefs that can be open.
    pub(crate) main_relief: [bool; 2],
    /// Whether a piston can reach an end stop.
    pub(crate) stop: bool,
    /// Bound on each node's own term `(d ln(beta) / dp) dp/dt` (the air in the oil
    /// softening with pressure) over the substep, 1/s: pump 1, pump 2, heads, rods.
    pub(crate) air: [f64; 8],
}

impl Plant {
    /// Gershgorin's bound on the stiffest mode of the pressure network linearised over
    /// the envelope `e` of states, with each orifice at its largest (laminar-band)
    /// conductance `g` and each open relief at its gain, 1/s; at least the fixed modes.
    ///
    /// The network's pressure rates are `dp/dt = D (q_valves(p))` with `D = diag(beta /
    /// V)` and `-dq/dp = L` a weighted Laplacian of the conductances (plus those to tank
    /// on its diagonal), symmetric and positive semi-definite; `D L` is similar to
    /// `D^(1/2) L D^(1/2)`, whose eigenvalues Gershgorin's theorem bounds by the largest
    /// row sum `d_i sum_j g_ij + sum_j g_ij sqrt(d_i d_j)`. The nodes are the two pump
    /// lines and the six chambers; the edges the meter-in, confluence and regeneration
    /// paths and the land leakage between them, and to tank the meter-out paths, the
    /// open-centre chains (their bypass lands in series), the reliefs and make-up checks
    /// and the leakage. Every term grows with the openings, the reciprocal volumes and
    /// the set of open reliefs, so the bound of an envelope bounds every state in it.
    #[inline(always)]
    pub(crate) fn envelope_bound(&self, e: &Envelope) -> f64 {
        let r = &self.rule;
        let hp = &self.model.params.hydraulics;
        let paths = &self.model.prep.paths;
        let shapes = &self.model.prep.valves;
        // Nodes: pump 1, pump 2, head of boom, arm, bucket, rod of boom, arm, bucket.
        let mut d = [r.d_line; 8];
        for i in 0..3 {
            d[2 + i] = e.d[i][0];
            d[5 + i] = e.d[i][1];
        }
        let sd = {
            let [a, b] = sqrt2([d[2], d[3]]);
            let [c, dd] = sqrt2([d[4], d[5]]);
            let [f, g] = sqrt2([d[6], d[7]]);
            [r.d_line.sqrt(), r.d_line.sqrt(), a, b, c, dd, f, g]
        };
        let mut sum = [0.0f64; 8];
        let mut cross = [0.0f64; 8];
        let mut edge = |a: usize, b: usize, g: f64| {
            sum[a] += g;
            sum[b] += g;
            let w = g * sd[a] * sd[b];
            cross[a] += w;
            cross[b] += w;
        };
        let series = |a: f64, b: f64| a * b / (a * a + b * b).sqrt();
        let c_g = r.c_g;
        let mut ground = [0.0f64; 8];
        let mut inv_bp = [0.0f64; 2];
        let mut bypass = |j: usize, a: f64| {
            inv_bp[j] += if a > 0.0 {
                1.0 / (a * a)
            } else {
                f64::INFINITY
            };
        };
        for i in 0..3 {
            let v = &shapes[i].v;
            let pump = PUMP_OF_LINK[i];
            let (head, rod) = (2 + i, 5 + i);
            bypass(pump, shapes[i].bypass_area(e.bypass_x[i]));
            let leak = v.leakage_m3pspa;
            edge(pump, head, leak);
            edge(pump, rod, leak);
            ground[head] += leak;
            ground[rod] += leak;
            for k in 0..2 {
                let node = [head, rod][k];
                if e.relief[i][k] {
                    ground[node] += hp.port_relief.gain_m3pspa;
                }
                if e.makeup[i][k] {
                    ground[node] += hp.makeup.gain_m3pspa;
                }
            }
            let f = e.opening[i];
            if f <= 0.0 {
                continue;
            }
            for (dir, &on) in e.dirs[i].iter().enumerate() {
                if !on {
                    continue;
                }
                let extend = dir == 1;
                let (filled, emptied) = if extend { (head, rod) } else { (rod, head) };
                edge(
                    pump,
                    filled,
                    c_g * series(v.meter_in_area_m2 * f, paths.meter_in[i][dir]),
                );
                ground[emptied] += c_g * series(v.meter_out_area_m2 * f, paths.meter_out[i][dir]);
                if paths.production && extend && (i == BOOM || i == ARM) {
                    // Boom 2 from pump 2, arm 2 from pump 1, into the head.
                    let k = if i == BOOM { 0 } else { 1 };
                    let a = paths.confluence_shapes[k].v.meter_in_area_m2;
                    edge(1 - pump, head, c_g * series(a * f, paths.confluence[k]));
                }
                let regen = (i == BOOM && !extend) || (i == ARM && extend);
                if paths.production && regen {
                    let (a_rg, k) = if i == BOOM {
                        (hp.regeneration.boom_area_m2, 0)
                    } else {
                        (hp.regeneration.arm_area_m2, 1)
                    };
                    edge(head, rod, c_g * series(a_rg * f, paths.regeneration[k]));
                }
            }
        }
        if paths.production {
            // The confluence sections' bypass lands: arm 2 on pump 1, boom 2 on pump 2.
            let [b2, a2] = paths.confluence_shapes;
            bypass(0, a2.bypass_area(e.conf_bypass_x[1]));
            bypass(1, b2.bypass_area(e.conf_bypass_x[0]));
        }
        for j in 0..2 {
            if inv_bp[j].is_finite() {
                ground[j] += c_g / inv_bp[j].sqrt();
            }
            if e.main_relief[j] {
                ground[j] += hp.main_relief.gain_m3pspa;
            }
        }
        let mut lam = r.floor;
        if e.stop {
            lam = lam.max(r.stop);
        }
        for k in 0..8 {
            lam = lam.max(d[k] * (sum[k] + ground[k]) + cross[k] + e.air[k]);
        }
        lam
    }
}
