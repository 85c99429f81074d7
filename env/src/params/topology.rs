//! The circuit's topology, written once: which pump feeds each main spool, the
//! confluence sections, the regeneration passages, the regeneration cut valve and the
//! holding valves of each [`CircuitVariant`].
//!
//! The derivative's stages, the substep rule (its Gershgorin bound, its named modes and
//! its constants), the flow paths of [`crate::hydraulics::Paths`], the rest state, the
//! reference's flow demand and the derivative oracle all read it. The derivative and the
//! substep rule are compiled for one [`LAYOUT`] (every section at its place, indices
//! folded at compile time); a plant switches the sections beyond the main spools on or
//! off as a whole, once, when it is built ([`Topology::has_sections`]). A variant that
//! [`Topology::fits`] does not describe fails to compile, and so does a layout that a
//! stage's algebra is not written for (the assertions beside each stage).
//!
//! A slot `k` of [`Topology::confluence`], [`Topology::regeneration`] and
//! [`Topology::holding`] takes its parameters from the `k`-th field of
//! [`ConfluenceParams`], [`RegenerationParams`] and [`HoldingValves`] (boom, arm) and a
//! holding valve's poppet opening from the state `HOLDING_VALVE + k`.

use super::circuit::{CircuitVariant, ConfluenceParams, ConfluenceSection, RegenerationParams};
use super::constants::{ARM, BOOM};
use super::valves::{HoldingValveParams, HoldingValves};

/// The index of a retracting motion in the `[retract, extend]` pairs of the circuit.
pub const RETRACT: usize = 0;
/// The index of an extending motion (boom up, arm in, bucket curl).
pub const EXTEND: usize = 1;

/// A cylinder's chamber.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Chamber {
    /// The head side (port A), filled when extending.
    Head,
    /// The rod side (port B), filled when retracting.
    Rod,
}

impl Chamber {
    /// The chamber that a spool metering in direction `dir` ([`RETRACT`], [`EXTEND`]) fills.
    pub const fn filled(dir: usize) -> Self {
        if dir == EXTEND {
            Chamber::Head
        } else {
            Chamber::Rod
        }
    }

    /// The chamber that a spool metering in direction `dir` empties.
    pub const fn emptied(dir: usize) -> Self {
        if dir == EXTEND {
            Chamber::Rod
        } else {
            Chamber::Head
        }
    }

    /// The direction in which the main spool meters out of this chamber (the head's:
    /// retract).
    pub const fn meter_out_dir(self) -> usize {
        match self {
            Chamber::Head => RETRACT,
            Chamber::Rod => EXTEND,
        }
    }

    /// The index of this chamber in `[head, rod]` pairs.
    pub const fn index(self) -> usize {
        match self {
            Chamber::Head => 0,
            Chamber::Rod => 1,
        }
    }

    const fn eq(self, other: Self) -> bool {
        self.index() == other.index()
    }
}

/// A motion of one link: its main spool metering in one direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Motion {
    /// The link ([`BOOM`], [`ARM`], [`crate::params::BUCKET`]).
    pub link: usize,
    /// [`RETRACT`] or [`EXTEND`].
    pub dir: usize,
}

impl Motion {
    const fn eq(self, other: Self) -> bool {
        self.link == other.link && self.dir == other.dir
    }
}

/// A confluence section: a second spool in pump `pump`'s gallery and open-centre chain,
/// piloted with its main spool's side of the motion `on`, joining that pump's flow into
/// the chamber the motion fills (through that chamber's line, which the main spool's flow
/// shares).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Confluence {
    /// The motion whose pilot shifts the section.
    pub on: Motion,
    /// The pump whose flow it joins in (index 0 pump 1, 1 pump 2).
    pub pump: usize,
    /// The motion whose opening closes the section's feed by
    /// [`ConfluenceParams::boom_priority`] of it (a priority), if any.
    pub priority: Option<Motion>,
}

impl Confluence {
    const fn eq(self, other: Self) -> bool {
        self.on.eq(other.on)
            && self.pump == other.pump
            && match (self.priority, other.priority) {
                (Some(a), Some(b)) => a.eq(b),
                (None, None) => true,
                _ => false,
            }
    }
}

/// A regeneration passage: a check inside the spool from the chamber the motion `on`
/// empties into the one it fills, opening with the main spool's metering shape, through
/// the head and rod lines.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Regeneration {
    /// The motion it opens with.
    pub on: Motion,
}

/// A holding valve: a pilot-opened check on link `link`'s chamber `chamber`, towards the
/// chamber; the chamber's outflow (its meter-out path and any regeneration passage out of
/// it) meets its poppet, which the pilot of the motion metering out of the chamber opens.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Holding {
    /// The link.
    pub link: usize,
    /// The chamber it guards.
    pub chamber: Chamber,
}

impl Holding {
    /// The motion whose pilot opens it (the one that meters out of its chamber).
    pub const fn opened_by(self) -> Motion {
        Motion {
            link: self.link,
            dir: self.chamber.meter_out_dir(),
        }
    }
}

/// The topology of a circuit: its pumps, its sections and where they meet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Topology {
    /// The pump that feeds each link's main spool, whose open-centre chain holds its
    /// bypass land (index 0 pump 1, 1 pump 2).
    pub main_pump: [usize; 3],
    /// The confluence sections (slots: [`ConfluenceParams`]' boom, arm).
    pub confluence: [Option<Confluence>; 2],
    /// The regeneration passages (slots: [`RegenerationParams`]' boom, arm area).
    pub regeneration: [Option<Regeneration>; 2],
    /// The regeneration cut valve: on this extending motion the restricted return notch
    /// ([`crate::params::ValveParams::extend_meter_out_fraction`]) opens with the head
    /// pressure ([`RegenerationParams::arm_cut_pa`]); without it the notch stays
    /// restricted.
    pub regeneration_cut: Option<Motion>,
    /// The holding valves (slots: [`HoldingValves`]' boom, arm; state `HOLDING_VALVE + k`).
    pub holding: [Option<Holding>; 2],
}

/// The production circuit ([`CircuitVariant::Production`]): pump 1 feeds bucket, boom 1
/// and arm 2, pump 2 arm 1 and boom 2; boom up and arm in take both pumps, boom up with
/// priority over arm 2; boom down regenerates head to rod, arm in rod to head with the cut
/// valve; holding valves on the boom's head side and the arm's rod side.
pub const PRODUCTION: Topology = Topology {
    main_pump: [0, 1, 0],
    confluence: [
        Some(Confluence {
            on: Motion {
                link: BOOM,
                dir: EXTEND,
            },
            pump: 1,
            priority: None,
        }),
        Some(Confluence {
            on: Motion {
                link: ARM,
                dir: EXTEND,
            },
            pump: 0,
            priority: Some(Motion {
                link: BOOM,
                dir: EXTEND,
            }),
        }),
    ],
    regeneration: [
        Some(Regeneration {
            on: Motion {
                link: BOOM,
                dir: RETRACT,
            },
        }),
        Some(Regeneration {
            on: Motion {
                link: ARM,
                dir: EXTEND,
            },
        }),
    ],
    regeneration_cut: Some(Motion {
        link: ARM,
        dir: EXTEND,
    }),
    holding: [
        Some(Holding {
            link: BOOM,
            chamber: Chamber::Head,
        }),
        Some(Holding {
            link: ARM,
            chamber: Chamber::Rod,
        }),
    ],
};

/// The paper's Fig. 18 ([`CircuitVariant::Paper`]): pump 1 feeds boom and bucket, pump 2
/// the arm; nothing else.
pub const PAPER: Topology = Topology {
    main_pump: PRODUCTION.main_pump,
    confluence: [None, None],
    regeneration: [None, None],
    regeneration_cut: None,
    holding: [None, None],
};

/// The topology the derivative and the substep rule are compiled for: every section of
/// every variant at its place ([`Topology::fits`]).
pub const LAYOUT: Topology = PRODUCTION;

const _: () = assert!(PRODUCTION.fits(&LAYOUT) && PAPER.fits(&LAYOUT));

impl CircuitVariant {
    /// This circuit's topology.
    pub const fn topology(self) -> &'static Topology {
        match self {
            CircuitVariant::Production => &PRODUCTION,
            CircuitVariant::Paper => &PAPER,
        }
    }
}

impl Topology {
    /// Whether the derivative compiled for `layout` runs this topology: the same main
    /// pumps, and either every section of `layout` (confluence, regeneration, cut valve,
    /// holding valves) at its place or none of them.
    pub const fn fits(&self, layout: &Topology) -> bool {
        let mut same = true;
        let mut i = 0;
        while i < 3 {
            same &= self.main_pump[i] == layout.main_pump[i];
            i += 1;
        }
        let (mut all, mut none) = (true, true);
        let mut k = 0;
        while k < 2 {
            match (self.confluence[k], layout.confluence[k]) {
                (Some(a), Some(b)) => {
                    all &= a.eq(b);
                    none = false;
                }
                (None, _) => all = false,
                (Some(_), None) => (all, none) = (false, false),
            }
            match (self.regeneration[k], layout.regeneration[k]) {
                (Some(a), Some(b)) => {
                    all &= a.on.eq(b.on);
                    none = false;
                }
                (None, _) => all = false,
                (Some(_), None) => (all, none) = (false, false),
            }
            match (self.holding[k], layout.holding[k]) {
                (Some(a), Some(b)) => {
                    all &= a.link == b.link && a.chamber.eq(b.chamber);
                    none = false;
                }
                (None, _) => all = false,
                (Some(_), None) => (all, none) = (false, false),
            }
            k += 1;
        }
        match (self.regeneration_cut, layout.regeneration_cut) {
            (Some(a), Some(b)) => {
                all &= a.eq(b);
                none = false;
            }
            (None, _) => all = false,
            (Some(_), None) => (all, none) = (false, false),
        }
        same && (all || none)
    }

    /// Whether the circuit has the sections beyond the main spools (all of them: a
    /// topology that [`Self::fits`] has all or none).
    pub const fn has_sections(&self) -> bool {
        self.confluence[0].is_some()
    }

    /// The confluence slot on motion `(link, dir)`, if any.
    pub const fn confluence_on(&self, link: usize, dir: usize) -> Option<usize> {
        let mut k = 0;
        while k < 2 {
            if let Some(c) = self.confluence[k] {
                if c.on.link == link && c.on.dir == dir {
                    return Some(k);
                }
            }
            k += 1;
        }
        None
    }

    /// The regeneration slot on motion `(link, dir)`, if any.
    pub const fn regeneration_on(&self, link: usize, dir: usize) -> Option<usize> {
        let mut k = 0;
        while k < 2 {
            if let Some(r) = self.regeneration[k] {
                if r.on.link == link && r.on.dir == dir {
                    return Some(k);
                }
            }
            k += 1;
        }
        None
    }

    /// The holding valve slot guarding link `link`'s `chamber`, if any.
    pub const fn holding_on(&self, link: usize, chamber: Chamber) -> Option<usize> {
        let mut k = 0;
        while k < 2 {
            if let Some(h) = self.holding[k] {
                if h.link == link && h.chamber.eq(chamber) {
                    return Some(k);
                }
            }
            k += 1;
        }
        None
    }

    /// Whether the meter-in line into link `link`'s chamber filled by `dir` carries a
    /// confluence section's flow too (the path then sees it at half its area).
    pub const fn line_shared(&self, link: usize, dir: usize) -> bool {
        self.confluence_on(link, dir).is_some()
    }

    /// [`Self::confluence_on`] of every motion: `[link][dir]`.
    pub const fn confluence_table(&self) -> [[Option<usize>; 2]; 3] {
        let mut t = [[None; 2]; 3];
        let mut i = 0;
        while i < 3 {
            t[i] = [
                self.confluence_on(i, RETRACT),
                self.confluence_on(i, EXTEND),
            ];
            i += 1;
        }
        t
    }

    /// [`Self::regeneration_on`] of every motion: `[link][dir]`.
    pub const fn regeneration_table(&self) -> [[Option<usize>; 2]; 3] {
        let mut t = [[None; 2]; 3];
        let mut i = 0;
        while i < 3 {
            t[i] = [
                self.regeneration_on(i, RETRACT),
                self.regeneration_on(i, EXTEND),
            ];
            i += 1;
        }
        t
    }

    /// [`Self::holding_on`] of every chamber: `[link][head, rod]`.
    pub const fn holding_table(&self) -> [[Option<usize>; 2]; 3] {
        let mut t = [[None; 2]; 3];
        let mut i = 0;
        while i < 3 {
            t[i] = [
                self.holding_on(i, Chamber::Head),
                self.holding_on(i, Chamber::Rod),
            ];
            i += 1;
        }
        t
    }

    /// The main spools in pump `pump`'s open-centre chain, in link order; `N` must be
    /// their number (a compile-time error otherwise, where it is a constant).
    pub const fn main_chain<const N: usize>(&self, pump: usize) -> [usize; N] {
        let mut out = [0; N];
        let (mut i, mut n) = (0, 0);
        while i < 3 {
            if self.main_pump[i] == pump {
                assert!(n < N, "more main spools on the pump than the chain holds");
                out[n] = i;
                n += 1;
            }
            i += 1;
        }
        assert!(n == N, "fewer main spools on the pump than the chain holds");
        out
    }

    /// The confluence slots in pump `pump`'s open-centre chain, in slot order; `N` must
    /// be their number.
    pub const fn confluence_chain<const N: usize>(&self, pump: usize) -> [usize; N] {
        let mut out = [0; N];
        let (mut k, mut n) = (0, 0);
        while k < 2 {
            if let Some(c) = self.confluence[k] {
                if c.pump == pump {
                    assert!(
                        n < N,
                        "more confluence sections on the pump than the chain holds"
                    );
                    out[n] = k;
                    n += 1;
                }
            }
            k += 1;
        }
        assert!(
            n == N,
            "fewer confluence sections on the pump than the chain holds"
        );
        out
    }

    /// Confluence slot `k` of a layout that has it.
    pub const fn confluence_at(&self, k: usize) -> Confluence {
        self.confluence[k].expect("the layout has every confluence slot")
    }

    /// Regeneration slot `k` of a layout that has it.
    pub const fn regeneration_at(&self, k: usize) -> Regeneration {
        self.regeneration[k].expect("the layout has every regeneration slot")
    }

    /// Holding valve slot `k` of a layout that has it.
    pub const fn holding_at(&self, k: usize) -> Holding {
        self.holding[k].expect("the layout has every holding valve slot")
    }
}

impl Topology {
    /// How the cylinder flows `flow` (m^3/s, each link's filled chamber's) at the piston
    /// velocities `ld` (m/s; their signs the motions) load the pumps of `Q` (m^3/s) each:
    /// which links draw on both pumps now (a confluence section on their motion), and
    /// each pump's least peak load over the splits of the shared flows, m^3/s (for
    /// [`crate::task::Reference::flow_demand`]).
    ///
    /// A link that a confluence section joins shares its flow between the pumps; one
    /// whose section a priority closes can draw at most `(1 - priority b) Q` from the
    /// section's pump (`b` the priority motion's flow over both pumps', 0 unless that
    /// motion is confluent too), the rest from its own. With a confluence each pump's
    /// load is at least half of all flows; without, each carries its own links' flows.
    pub fn pump_loads(
        &self,
        flow: &[f64; 3],
        ld: &[f64; 3],
        q: f64,
        priority: f64,
    ) -> ([bool; 3], [f64; 2]) {
        let moving = |m: Motion| {
            (m.dir == EXTEND && ld[m.link] > 0.0) || (m.dir == RETRACT && ld[m.link] < 0.0)
        };
        let confluent_in = |m: Motion| moving(m) && self.confluence_on(m.link, m.dir).is_some();
        let confluent = [0, 1, 2].map(|link| {
            [RETRACT, EXTEND]
                .into_iter()
                .any(|dir| confluent_in(Motion { link, dir }))
        });
        let own = |i: usize| if confluent[i] { 0.0 } else { flow[i] };
        // A confluent link whose section a priority closes: its flow beyond the cap.
        let beyond = |c: &Confluence| match c.priority {
            Some(m) if confluent_in(c.on) => {
                let b = if confluent_in(m) {
                    flow[m.link] / (2.0 * q)
                } else {
                    0.0
                };
                let cap = (1.0 - priority * b) * q;
                (flow[c.on.link] - cap).max(0.0)
            }
            _ => 0.0,
        };
        let shared = self.confluence.iter().any(Option::is_some);
        let total = flow.iter().sum::<f64>() / 2.0;
        let load = [0, 1].map(|j| {
            // Summed in order from the first term (no `0 +`): the bits of the sums
            // written out by hand before the topology was.
            let mut sum: Option<f64> = None;
            let mut add = |v: f64| sum = Some(sum.map_or(v, |s| s + v));
            for i in (0..3).filter(|&i| self.main_pump[i] == j) {
                add(own(i));
            }
            for c in self.confluence.iter().flatten() {
                if c.priority.is_some() && self.main_pump[c.on.link] == j {
                    add(beyond(c));
                }
            }
            let own_j = sum.unwrap_or(0.0);
            if shared {
                total.max(own_j)
            } else {
                own_j
            }
        });
        (confluent, load)
    }
}

impl ConfluenceParams {
    /// The parameters of confluence slot `k` (boom, arm).
    pub fn section(&self, k: usize) -> &ConfluenceSection {
        [&self.boom, &self.arm][k]
    }
}

impl RegenerationParams {
    /// The passage area at full stroke of regeneration slot `k` (boom, arm), m^2.
    #[inline(always)]
    pub fn area_m2(&self, k: usize) -> f64 {
        [self.boom_area_m2, self.arm_area_m2][k]
    }
}

impl HoldingValves {
    /// The parameters of holding valve slot `k` (boom, arm).
    pub fn slot(&self, k: usize) -> &HoldingValveParams {
        [&self.boom, &self.arm][k]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_variant_fits_the_layout_and_only_its_own_sections() {
        assert!(PRODUCTION.has_sections() && !PAPER.has_sections());
        for v in [CircuitVariant::Production, CircuitVariant::Paper] {
            assert!(v.topology().fits(&LAYOUT));
        }
        // A topology with some of the layout's sections but not all does not fit.
        let partial = Topology {
            holding: [None, None],
            ..PRODUCTION
        };
        assert!(!partial.fits(&LAYOUT));
        let moved = Topology {
            main_pump: [1, 1, 0],
            ..PAPER
        };
        assert!(!moved.fits(&LAYOUT));
    }

    #[test]
    fn the_tables_name_the_slots() {
        let t = PRODUCTION.confluence_table();
        assert_eq!(t[BOOM], [None, Some(0)]);
        assert_eq!(t[ARM], [None, Some(1)]);
        assert_eq!(PRODUCTION.regeneration_table()[BOOM], [Some(0), None]);
        assert_eq!(PRODUCTION.holding_table()[ARM], [None, Some(1)]);
        assert_eq!(PRODUCTION.main_chain::<2>(0), [0, 2]);
        assert_eq!(PRODUCTION.confluence_chain::<1>(0), [1]);
        assert_eq!(PAPER.confluence_table(), [[None; 2]; 3]);
    }
}
