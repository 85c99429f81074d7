//! Gershgorin's bound on the pressure network's stiffest mode over an envelope of
//! states.

use crate::lanes::sqrt2;
use crate::params::topology::LAYOUT;
use crate::params::PUMP_OF_LINK;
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
    /// Smallest extending displacement `max(x, 0)` of the link of each confluence slot
    /// (boom, arm: the widest bypass of their confluence sections, which shift on boom up
    /// and arm in only).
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

/// The motions that carry each confluence slot and each regeneration slot of the layout
/// ([`crate::params::Topology::confluence_on`], `regeneration_on`): `[link][dir]`.
const CONFLUENCE_ON: [[Option<usize>; 2]; 3] = LAYOUT.confluence_table();
/// As [`CONFLUENCE_ON`] for the regeneration passages.
const REGENERATION_ON: [[Option<usize>; 2]; 3] = LAYOUT.regeneration_table();
/// The pump of each confluence slot (boom 2, arm 2).
const CONFLUENCE_PUMP: [usize; 2] = [LAYOUT.confluence_at(0).pump, LAYOUT.confluence_at(1).pump];

/// The pressure network's nodes in [`Plant::network`]'s order: pump 1, pump 2, the head
/// of boom, arm, bucket, the rod of boom, arm, bucket.
pub(crate) const NETWORK_NODES: usize = 8;

/// What [`Plant::network`] hands its conductances to: an edge between two nodes, or one
/// to tank.
pub(crate) trait Network {
    /// A conductance `g` (m^3/(s Pa)) between nodes `a` and `b`.
    fn edge(&mut self, a: usize, b: usize, g: f64);
    /// A conductance `g` from node `a` to tank.
    fn ground(&mut self, a: usize, g: f64);
}

/// Gershgorin's row sums of `D^(1/2) L D^(1/2)`: each node's conductances to the others
/// and to tank, and their sum weighted by `sqrt(d_i d_j)`.
struct RowSums {
    /// `sqrt(d)` of each node.
    sd: [f64; NETWORK_NODES],
    /// `sum_j g_ij`.
    sum: [f64; NETWORK_NODES],
    /// `sum_j g_ij sqrt(d_i d_j)`.
    cross: [f64; NETWORK_NODES],
    /// The conductances to tank.
    ground: [f64; NETWORK_NODES],
}

impl Network for RowSums {
    #[inline(always)]
    fn edge(&mut self, a: usize, b: usize, g: f64) {
        self.sum[a] += g;
        self.sum[b] += g;
        let w = g * self.sd[a] * self.sd[b];
        self.cross[a] += w;
        self.cross[b] += w;
    }

    #[inline(always)]
    fn ground(&mut self, a: usize, g: f64) {
        self.ground[a] += g;
    }
}

impl Plant {
    /// `beta / V` of each node of the pressure network over the envelope `e`, Pa/m^3.
    #[inline(always)]
    pub(crate) fn network_d(&self, e: &Envelope) -> [f64; NETWORK_NODES] {
        let mut d = [self.rule.d_line; NETWORK_NODES];
        for i in 0..3 {
            d[2 + i] = e.d[i][0];
            d[5 + i] = e.d[i][1];
        }
        d
    }

    /// Gershgorin's bound on the stiffest mode of the pressure network linearised over
    /// the envelope `e` of states, with each orifice at its largest (laminar-band)
    /// conductance `g` and each open relief at its gain, 1/s; at least the fixed modes.
    ///
    /// The network's pressure rates are `dp/dt = D (q_valves(p))` with `D = diag(beta /
    /// V)` and `-dq/dp = L` a weighted Laplacian of the conductances (plus those to tank
    /// on its diagonal), symmetric and positive semi-definite; `D L` is similar to
    /// `D^(1/2) L D^(1/2)`, whose eigenvalues Gershgorin's theorem bounds by the largest
    /// row sum `d_i sum_j g_ij + sum_j g_ij sqrt(d_i d_j)`. The nodes and edges are those
    /// of [`Self::network`]. Every term grows with the openings, the reciprocal volumes
    /// and the set of open reliefs, so the bound of an envelope bounds every state in it.
    #[inline(always)]
    pub(crate) fn envelope_bound(&self, e: &Envelope) -> f64 {
        let r = &self.rule;
        // Nodes: pump 1, pump 2, head of boom, arm, bucket, rod of boom, arm, bucket.
        let d = self.network_d(e);
        let sd = {
            let [a, b] = sqrt2([d[2], d[3]]);
            let [c, dd] = sqrt2([d[4], d[5]]);
            let [f, g] = sqrt2([d[6], d[7]]);
            [r.d_line.sqrt(), r.d_line.sqrt(), a, b, c, dd, f, g]
        };
        let mut rows = RowSums {
            sd,
            sum: [0.0; NETWORK_NODES],
            cross: [0.0; NETWORK_NODES],
            ground: [0.0; NETWORK_NODES],
        };
        self.network(e, &mut rows);
        let mut lam = r.floor;
        if e.stop {
            lam = lam.max(r.stop);
        }
        for (k, dk) in d.iter().enumerate() {
            lam = lam.max(dk * (rows.sum[k] + rows.ground[k]) + rows.cross[k] + e.air[k]);
        }
        lam
    }

    /// The pressure network over the envelope `e`, its conductances handed to `net`
    /// (each at its largest over the envelope): the nodes are the two pump lines and the
    /// six chambers ([`NETWORK_NODES`]); the edges the meter-in, confluence and
    /// regeneration paths and the land leakage between them, and to tank the meter-out
    /// paths, the open-centre chains (their bypass lands in series), the reliefs and
    /// make-up checks and the leakage. The circuit's topology is the layout's
    /// ([`crate::params::topology::LAYOUT`]), its sections beyond the main spools counted
    /// where the circuit has them.
    #[inline(always)]
    pub(crate) fn network<N: Network>(&self, e: &Envelope, net: &mut N) {
        let r = &self.rule;
        let hp = &self.model.params.hydraulics;
        let paths = &self.model.prep.paths;
        let shapes = &self.model.prep.valves;
        let series = |a: f64, b: f64| a * b / (a * a + b * b).sqrt();
        let c_g = r.c_g;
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
            net.edge(pump, head, leak);
            net.edge(pump, rod, leak);
            net.ground(head, leak);
            net.ground(rod, leak);
            for k in 0..2 {
                let node = [head, rod][k];
                if e.relief[i][k] {
                    net.ground(node, hp.port_relief.gain_m3pspa);
                }
                if e.makeup[i][k] {
                    net.ground(node, hp.makeup.gain_m3pspa);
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
                net.edge(
                    pump,
                    filled,
                    c_g * series(v.meter_in_area_m2 * f, paths.meter_in[i][dir]),
                );
                net.ground(
                    emptied,
                    c_g * series(v.meter_out_area_m2 * f, paths.meter_out[i][dir]),
                );
                if !paths.production {
                    continue;
                }
                if let Some(k) = CONFLUENCE_ON[i][dir] {
                    // Boom 2 from pump 2, arm 2 from pump 1, into the chamber filled.
                    let a = paths.confluence_shapes[k].v.meter_in_area_m2;
                    net.edge(
                        CONFLUENCE_PUMP[k],
                        filled,
                        c_g * series(a * f, paths.confluence[k]),
                    );
                }
                if let Some(k) = REGENERATION_ON[i][dir] {
                    let a_rg = hp.regeneration.area_m2(k);
                    net.edge(head, rod, c_g * series(a_rg * f, paths.regeneration[k]));
                }
            }
        }
        if paths.production {
            // The confluence sections' bypass lands: arm 2 on pump 1, boom 2 on pump 2.
            for k in [1, 0] {
                let a = paths.confluence_shapes[k].bypass_area(e.conf_bypass_x[k]);
                bypass(CONFLUENCE_PUMP[k], a);
            }
        }
        for (j, inv) in inv_bp.into_iter().enumerate() {
            if inv.is_finite() {
                net.ground(j, c_g / inv.sqrt());
            }
            if e.main_relief[j] {
                net.ground(j, hp.main_relief.gain_m3pspa);
            }
        }
    }
}
