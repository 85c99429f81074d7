//! The plant: state, the derivative as a short sequence of named stages, the RK4 substep
//! loop with zero-order hold, divergence checks and sensing.

use crate::error::{CommandError, ParamError, StepError};
use crate::friction::{self, CylinderFriction, Mode};
use crate::hydraulics::{series_area, Circuit, Paths, ValveShape};
use crate::lanes::{div2, root4_div2, sin_cos_near, sqrt2};
use crate::linkage::Linkage;
use crate::mechanics::{absolute_rates, absolute_sin_cos, RigidFront};
use crate::params::{PlantParams, SoilParams, ARM, BOOM, LINK_NAMES, PUMP_OF_LINK};
use crate::soil::CuttingTable;
use rand::Rng;
use rand_distr::{Distribution, Normal};

/// Number of continuous scalar states.
pub const N_STATES: usize = 27;

/// Decaying states (pilot pressures, spool positions and rates, the soil floor) smaller in
/// magnitude than this are set to zero after each control step, so that they never decay
/// into subnormal floats (which cost ~100x per operation on x86: a 300 s hold ran 3.7x
/// slower per step than motion). In the units of those states (fractions of the pilot
/// pressure and spool stroke, 1/s, m) 1e-12 is far below anything the model resolves: the
/// metering lands stay closed below 30 % of the stroke. Deterministic like the rest.
pub const FLUSH_BELOW: f64 = 1e-12;

mod ix {
    pub const Q: usize = 0;
    pub const QD: usize = 3;
    pub const PA: usize = 6;
    pub const PB: usize = 9;
    pub const PP: usize = 12;
    pub const EPS: usize = 14;
    pub const PILOT: usize = 16;
    pub const X: usize = 19;
    pub const V: usize = 22;
    pub const FLOOR: usize = 25;
    pub const CARRY: usize = 26;
}

/// Joint positions and rates.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MechState {
    /// Joint angles (boom, arm, bucket), rad; conventions in [`crate::params`].
    pub q: [f64; 3],
    /// Joint rates, rad/s.
    pub qd: [f64; 3],
}

/// Pressures and pump regulator states.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HydState {
    /// Head-side (cap) chamber pressure of each link's cylinder(s), Pa gauge.
    pub p_head: [f64; 3],
    /// Rod-side chamber pressure, Pa gauge.
    pub p_rod: [f64; 3],
    /// Pump line pressures (pump 1, pump 2), Pa gauge.
    pub p_pump: [f64; 2],
    /// Pump displacement as a fraction of maximum, 1.
    pub displacement: [f64; 2],
}

/// Pilot stage states.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PilotState {
    /// EPPR pilot pressure, signed (positive acts to extend), as a fraction of the
    /// maximum pilot pressure, 1.
    pub pilot: [f64; 3],
    /// Main spool position, fraction of its one-sided stroke, 1.
    pub spool: [f64; 3],
    /// Main spool velocity, 1/s.
    pub spool_rate: [f64; 3],
}

/// Soil states (zero in free space).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SoilState {
    /// Depth below the surface down to which the soil under the tip has been cut or
    /// pressed (the floor the normal support acts from), m.
    pub floor_m: f64,
    /// Volume of cut soil carried in the bucket (in place, before swell), m^3.
    pub carried_m3: f64,
}

/// The full state of the plant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlantState {
    /// Simulation time, s.
    pub time_s: f64,
    /// Mechanics.
    pub mech: MechState,
    /// Hydraulics.
    pub hyd: HydState,
    /// Pilot stage.
    pub pilot: PilotState,
    /// Soil floor and carried soil.
    pub soil: SoilState,
    /// Friction mode of each cylinder (discrete state, [`crate::friction`]): stuck or
    /// sliding. Not part of [`Self::to_vector`].
    pub friction: [Mode; 3],
}

impl PlantState {
    /// The continuous states as a flat vector (layout: q, qd, p_head, p_rod, p_pump,
    /// displacement, pilot, spool, spool_rate, soil floor, carried soil), for analysis
    /// tools. The friction modes are not in it.
    pub fn to_vector(&self) -> [f64; N_STATES] {
        self.pack()
    }

    /// Inverse of [`Self::to_vector`], with every cylinder's friction mode that of a
    /// joint at rest if its rate is zero and sliding in the direction of its rate otherwise.
    pub fn from_vector(time_s: f64, x: &[f64; N_STATES]) -> Self {
        let mut s = Self::unpack(time_s, x);
        s.friction = s.mech.qd.map(Mode::sliding);
        s
    }

    /// This state with its continuous part replaced by `x` (the friction modes kept).
    pub fn with_vector(&self, x: &[f64; N_STATES]) -> Self {
        Self {
            friction: self.friction,
            ..Self::unpack(self.time_s, x)
        }
    }

    /// The friction modes made consistent with the joint rates: a stuck cylinder with a
    /// non-zero rate is sliding in the direction of that rate.
    fn consistent_modes(&self) -> [Mode; 3] {
        let mut m = self.friction;
        for (mi, &qd) in m.iter_mut().zip(&self.mech.qd) {
            if mi.is_stuck() && qd != 0.0 {
                *mi = Mode::sliding(qd);
            }
        }
        m
    }

    fn pack(&self) -> [f64; N_STATES] {
        let mut x = [0.0; N_STATES];
        x[ix::Q..ix::Q + 3].copy_from_slice(&self.mech.q);
        x[ix::QD..ix::QD + 3].copy_from_slice(&self.mech.qd);
        x[ix::PA..ix::PA + 3].copy_from_slice(&self.hyd.p_head);
        x[ix::PB..ix::PB + 3].copy_from_slice(&self.hyd.p_rod);
        x[ix::PP..ix::PP + 2].copy_from_slice(&self.hyd.p_pump);
        x[ix::EPS..ix::EPS + 2].copy_from_slice(&self.hyd.displacement);
        x[ix::PILOT..ix::PILOT + 3].copy_from_slice(&self.pilot.pilot);
        x[ix::X..ix::X + 3].copy_from_slice(&self.pilot.spool);
        x[ix::V..ix::V + 3].copy_from_slice(&self.pilot.spool_rate);
        x[ix::FLOOR] = self.soil.floor_m;
        x[ix::CARRY] = self.soil.carried_m3;
        x
    }

    fn unpack(time_s: f64, x: &[f64; N_STATES]) -> Self {
        let a3 = |i: usize| [x[i], x[i + 1], x[i + 2]];
        let a2 = |i: usize| [x[i], x[i + 1]];
        Self {
            time_s,
            mech: MechState {
                q: a3(ix::Q),
                qd: a3(ix::QD),
            },
            hyd: HydState {
                p_head: a3(ix::PA),
                p_rod: a3(ix::PB),
                p_pump: a2(ix::PP),
                displacement: a2(ix::EPS),
            },
            pilot: PilotState {
                pilot: a3(ix::PILOT),
                spool: a3(ix::X),
                spool_rate: a3(ix::V),
            },
            soil: SoilState {
                floor_m: x[ix::FLOOR],
                carried_m3: x[ix::CARRY],
            },
            friction: [Mode::Stuck; 3],
        }
    }
}

/// Quantities computed along the way, for logging and the output CSV.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Outputs {
    /// Piston displacements, m.
    pub piston: [f64; 3],
    /// Piston velocities, m/s.
    pub piston_rate: [f64; 3],
    /// Net cylinder force from pressures (extending positive), N.
    pub cylinder_force: [f64; 3],
    /// Friction force opposing motion (seal and pin), N; for a stuck cylinder the force
    /// that holds it.
    pub friction_force: [f64; 3],
    /// Breakaway force (seal static friction plus pin friction at the present load), N.
    pub breakaway_force: [f64; 3],
    /// End-stop force, N.
    pub end_stop_force: [f64; 3],
    /// Pump flows, m^3/s.
    pub pump_flow: [f64; 2],
    /// Centre-bypass flows, m^3/s.
    pub bypass_flow: [f64; 2],
    /// Main relief flows, m^3/s.
    pub relief_flow: [f64; 2],
    /// Negative-control pressures, Pa.
    pub negative_control_pressure: [f64; 2],
    /// Flow from each pump line into each link's valve, m^3/s.
    pub valve_supply_flow: [f64; 3],
    /// Bucket tip position, m.
    pub tip: [f64; 2],
    /// Soil force on the bucket (base frame): support, support friction and cutting
    /// resistance, N.
    pub contact_force: [f64; 2],
    /// Cutting resistance part of [`Self::contact_force`], N.
    pub cutting_force: [f64; 2],
    /// Rake angle of the bucket's cutting face (tip to bucket pin) against the soil
    /// surface behind it, rad (0 unless cutting).
    pub rake_angle: f64,
    /// Tip velocity in the base frame (soil runs only; 0 in free space), m/s.
    pub tip_rate: [f64; 2],
    /// Penetration depth of the tip below the soil surface (0 if above), m.
    pub penetration: f64,
}

/// What the sensors report at a control instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Measurement {
    /// Joint angles quantised by the resolvers (plus noise if configured), rad.
    pub q: [f64; 3],
    /// Piston displacements computed from the measured angles, m.
    pub piston: [f64; 3],
    /// Head-side pressures, Pa.
    pub p_head: [f64; 3],
    /// Rod-side pressures, Pa.
    pub p_rod: [f64; 3],
    /// Pump pressures, Pa.
    pub p_pump: [f64; 2],
}

/// Penetration over which the soil's normal damping builds up, m: the damping force is
/// `c v_n d / (d + d_0)`, so the contact force is continuous at first touch (a damper
/// acting at zero penetration would jump to `c |v_n|`; Hunt-Crossley-type contact). 1 mm
/// (estimated: small against the centimetres of penetration the support is for).
const SOIL_DAMPING_ONSET_M: f64 = 1e-3;

/// Stick-slip events located inside one substep at most ([`Plant::step`]); further
/// events in the same substep are applied at its end.
const MAX_EVENTS: usize = 6;

/// The substep keeps `|lambda dt|` of the stiffest mode at most this, inside RK4's
/// stability interval on the negative real axis (2.785).
const RK4_STEP_BOUND: f64 = 2.5;

/// Upper bound on joint rates accepted as physical, rad/s.
const MAX_JOINT_RATE: f64 = 60.0;
/// How far a joint may pass its stroke range (into the end stop) before the state is
/// declared non-physical, rad.
const MAX_OVERTRAVEL: f64 = 0.35;

/// The hydraulic excavator plant.
#[derive(Debug, Clone)]
pub struct Plant {
    params: PlantParams,
    front: RigidFront,
    linkage: Linkage,
    circuit: Circuit,
    areas: [[f64; 2]; 3],
    prep: Prepared,
    rule: SubstepRule,
    /// Smallest effective piston masses over the joint ranges, kg.
    m_eff: [f64; 3],
    /// The largest tip mobility `trace(J M^-1 J^T)` over the joint ranges, 1/kg (for the
    /// soil contact modes of the substep rule, [`Plant::contact_bound`]).
    tip_mobility: f64,
    substeps: u32,
    substeps_taken: u64,
    state: PlantState,
}

/// Constants of the state-dependent substep rule ([`Plant::stiffness_at`]).
#[derive(Debug, Clone, Copy)]
struct SubstepRule {
    /// Bulk modulus of the oil (the stiffest, at high pressure), Pa.
    beta: f64,
    /// Laminar-band conductance of an orifice per unit area, `Cd sqrt(2 / rho) /
    /// sqrt(p_lam)`, m^3/(s Pa m^2).
    c_g: f64,
    /// `beta / V_line`, Pa/m^3.
    d_line: f64,
    /// The stiffest of the modes outside the pressure network (seal friction, oil
    /// column, spool), 1/s.
    floor: f64,
    /// The end-stop mode, 1/s (counted where a piston can reach its stop).
    stop: f64,
    /// The bound over all states, 1/s ([`Plant::stable_substeps`]).
    worst: f64,
    /// The longest substep the rule can choose, s: the horizon over which the spool,
    /// piston and pressure travel are bounded.
    h_max: f64,
}

/// What the states within one substep can reach, for the substep rule
/// ([`Plant::envelope_bound`]).
#[derive(Debug, Clone, Copy)]
struct Envelope {
    /// Largest metering opening of each spool ([`ValveShape::opening`]).
    opening: [f64; 3],
    /// Directions each spool can meter in, `[retract, extend]`.
    dirs: [[bool; 2]; 3],
    /// Smallest spool displacement |x| of each (the widest bypass).
    bypass_x: [f64; 3],
    /// Smallest extending displacement `max(x, 0)` of boom and arm (the widest bypass of
    /// their confluence sections, which shift on boom up and arm in only).
    conf_bypass_x: [f64; 2],
    /// `beta / V` at the smallest volume of each link's head and rod chamber, Pa/m^3.
    d: [[f64; 2]; 3],
    /// Port reliefs that can be open (head, rod).
    relief: [[bool; 2]; 3],
    /// Make-up checks that can be open (head, rod).
    makeup: [[bool; 2]; 3],
    /// Main reliefs that can be open.
    main_relief: [bool; 2],
    /// Whether a piston can reach an end stop.
    stop: bool,
    /// Bound on each node's own term `(d ln(beta) / dp) dp/dt` (the air in the oil
    /// softening with pressure) over the substep, 1/s: pump 1, pump 2, heads, rods.
    air: [f64; 8],
}

/// Constants of the derivative prepared from the parameters: reciprocals of its constant
/// divisors, the soil frame.
#[derive(Debug, Clone)]
struct Prepared {
    /// `1 / tau_eppr`, 1/s.
    inv_eppr_tau: f64,
    /// `w^2` of the main spool, 1/s^2.
    spool_w2: f64,
    /// `2 zeta w` of the main spool, 1/s.
    spool_2zw: f64,
    /// Valve geometry.
    valves: [ValveShape; 3],
    /// Flow paths of the circuit.
    paths: Paths,
    /// `1 / tau_pump`, 1/s.
    inv_pump_tau: f64,
    /// Friction constants of each cylinder.
    friction: [CylinderFriction; 3],
    /// Cutting-resistance table of the soil (None in free space or without unit weight).
    cutting: Option<CuttingTable>,
    /// Sine and cosine of the soil incline (0, 1 without soil).
    soil_frame: (f64, f64),
    /// `1 / cut_length` of the soil, 1/m (0 without soil).
    inv_cut_length: f64,
}

impl Prepared {
    fn new(p: &PlantParams) -> Self {
        let pil = &p.pilot;
        let w = pil.spool_natural_frequency_radps;
        Self {
            inv_eppr_tau: 1.0 / pil.eppr_time_constant_s,
            spool_w2: w * w,
            spool_2zw: 2.0 * pil.spool_damping_ratio * w,
            valves: p.hydraulics.valves.each_ref().map(ValveShape::new),
            paths: Paths::new(&p.hydraulics),
            inv_pump_tau: 1.0 / p.hydraulics.pump_time_constant_s,
            friction: [0, 1, 2].map(|i| CylinderFriction::new(&p.actuators, i)),
            cutting: p
                .soil
                .filter(|s| s.unit_weight_npm3 > 0.0)
                .map(|s| CuttingTable::new(s.friction_angle_rad, s.friction_coefficient.atan())),
            soil_frame: p.soil.map_or((0.0, 1.0), |s| s.incline_rad.sin_cos()),
            inv_cut_length: p.soil.map_or(0.0, |s| 1.0 / s.cut_length_m),
        }
    }
}

/// What the stages after the kinematics share: cylinder and link kinematics at one
/// state.
#[derive(Debug, Clone, Copy)]
struct Kinematics {
    /// Joint rates, rad/s.
    qd: [f64; 3],
    /// Piston displacements, m.
    l: [f64; 3],
    /// Piston displacement per joint angle, `dl/dq`, m/rad.
    jac: [f64; 3],
    /// Piston velocities, m/s.
    ld: [f64; 3],
    /// Sines and cosines of the absolute link angles.
    sc: [(f64, f64); 3],
    /// Absolute link angular rates, rad/s.
    phid: [f64; 3],
}

/// Net flow that the valves (metering, leakage, port reliefs and make-up checks) deliver
/// into each chamber, m^3/s, before the piston's displacement flow.
#[derive(Debug, Clone, Copy, Default)]
struct ChamberFlows {
    /// Into each link's head side.
    head: [f64; 3],
    /// Into each link's rod side.
    rod: [f64; 3],
}

/// The integrator's state within a control step: the packed state, the sines and
/// cosines of its joint angles, the derivative there and its holding forces.
#[derive(Debug, Clone, Copy)]
struct Substep {
    x: [f64; N_STATES],
    sq: [(f64, f64); 3],
    k1: [f64; N_STATES],
    holding: Holding,
}

/// Holding forces of the stuck cylinders at one evaluation of the derivative.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Holding {
    /// Friction force that holds each stuck cylinder at rest (opposing extension
    /// positive), N; 0 for sliding cylinders.
    force: [f64; 3],
    /// Breakaway force of each cylinder at its present load, N.
    breakaway: [f64; 3],
    /// Which cylinders were held.
    held: [bool; 3],
}

impl Holding {
    /// How far cylinder `i`'s holding force exceeds its breakaway force (> 0: it slips),
    /// N; `None` if it is not held.
    fn excess(&self, i: usize) -> Option<f64> {
        self.held[i].then(|| self.force[i].abs() - self.breakaway[i])
    }

    /// For each held cylinder whose holding force exceeds breakaway, the direction it
    /// slides in (+1 or -1), else 0.
    fn release(&self) -> [f64; 3] {
        [0, 1, 2].map(|i| {
            if self.held[i] {
                friction::release(Mode::Stuck, self.force[i], self.breakaway[i]).direction()
            } else {
                0.0
            }
        })
    }
}

/// What the friction stage hands to the rigid-body stage.
#[derive(Debug, Clone, Copy)]
struct Frictions {
    /// Joint torques of pressure, sliding friction and end stops, N m.
    tau: [f64; 3],
    /// Joints held by static friction.
    held: [bool; 3],
    /// Breakaway force of each cylinder at its present load, N.
    breakaway: [f64; 3],
}

impl Plant {
    /// Builds a plant from validated parameters, at the default posture
    /// ([`Plant::DEFAULT_POSTURE_DEG`]) in hydrostatic equilibrium.
    pub fn new(params: PlantParams) -> Result<Self, ParamError> {
        params.validate()?;
        let front = RigidFront::new(&params.mechanics);
        let lengths = front.lengths();
        let linkage = Linkage::new(&params.actuators, lengths[0], lengths[1])?;
        let circuit = Circuit::new(&params.hydraulics);
        let areas = params
            .actuators
            .cylinders()
            .map(|c| [c.head_area(), c.rod_area()]);
        let prep = Prepared::new(&params);
        let m_eff = smallest_piston_masses(&front, &linkage);
        let tip_mobility = largest_tip_mobility(&front, &linkage);
        let mut plant = Self {
            params,
            front,
            linkage,
            circuit,
            areas,
            prep,
            rule: SubstepRule {
                beta: 0.0,
                c_g: 0.0,
                d_line: 0.0,
                floor: 0.0,
                stop: 0.0,
                worst: 0.0,
                h_max: 0.0,
            },
            m_eff,
            tip_mobility,
            substeps: 1,
            substeps_taken: 0,
            state: PlantState::default(),
        };
        plant.init_substep_rule();
        plant.substeps = match plant.params.integrator.substeps {
            0 => plant.stable_substeps(),
            n => n,
        };
        plant.reset(Self::DEFAULT_POSTURE_DEG.map(f64::to_radians))?;
        Ok(plant)
    }

    /// Default start posture (boom, arm, bucket), deg: a raised, mid-range posture. The
    /// tip is 7.58 m ahead of and 1.39 m below the boom foot pin (0.56 m above the default
    /// ground); boom at 63 %, arm at 32 %, bucket at 40 % of their stroke ranges.
    pub const DEFAULT_POSTURE_DEG: [f64; 3] = [20.0, 60.0, 50.0];

    /// Puts the front at rest at joint angles `q` (rad) with chamber pressures that hold
    /// it against gravity, pilot and spools at neutral and pumps at standby. Fails if a
    /// joint angle is outside the range its stroke allows.
    pub fn reset(&mut self, q: [f64; 3]) -> Result<(), ParamError> {
        for (i, &qi) in q.iter().enumerate() {
            let [lo, hi] = self.linkage.joint_range(i);
            if !(qi.is_finite() && qi >= lo && qi <= hi) {
                return Err(ParamError::Posture {
                    link: LINK_NAMES[i],
                    value_deg: qi.to_degrees(),
                    min_deg: lo.to_degrees(),
                    max_deg: hi.to_degrees(),
                });
            }
        }
        let h = &self.params.hydraulics;
        let p_standby = self.standby_pressure();
        let p_base = 0.25 * (p_standby[0] + p_standby[1]);
        let tau = self.front.gravity_torques(&q);
        let mut p_head = [0.0; 3];
        let mut p_rod = [0.0; 3];
        for i in 0..3 {
            let (_, j) = self.linkage.piston_geom(i, q[i]).expect("inside range");
            let f = if self.params.switches.hydraulics {
                tau[i] / j
            } else {
                0.0
            };
            let [aa, ab] = self.areas[i];
            if f >= 0.0 {
                p_rod[i] = p_base;
                p_head[i] = (f + p_base * ab) / aa;
            } else {
                p_head[i] = p_base;
                p_rod[i] = (p_base * aa - f) / ab;
            }
        }
        let standby = h.pump_standby_flow_m3ps / h.pump_max_flow_m3ps;
        // A bucket that starts below the surface rests in a cut of its own depth.
        let floor_m = self.params.soil.map_or(0.0, |soil| {
            let (sa, ca) = self.prep.soil_frame;
            let tip = self.front.pins(&q).tip;
            (-(-sa * (tip[0] - soil.point_m[0]) + ca * (tip[1] - soil.point_m[1]))).max(0.0)
        });
        self.state = PlantState {
            time_s: 0.0,
            mech: MechState { q, qd: [0.0; 3] },
            hyd: HydState {
                p_head,
                p_rod,
                p_pump: p_standby,
                displacement: [standby; 2],
            },
            pilot: PilotState::default(),
            soil: SoilState {
                floor_m,
                carried_m3: 0.0,
            },
            friction: [Mode::Stuck; 3],
        };
        Ok(())
    }

    /// Pump line pressures at neutral (the rest state): standby flow through each pump's
    /// open-centre chain in series with its negative-control orifice (bisection on the
    /// orifice law), Pa. Pump 1's chain has the bypass lands of boom 1 and bucket (and
    /// arm 2 in the production circuit), pump 2's that of arm 1 (and boom 2).
    pub fn standby_pressure(&self) -> [f64; 2] {
        let h = &self.params.hydraulics;
        let mut p = [0.0; 2];
        for (pump, pp) in p.iter_mut().enumerate() {
            let mut a: Vec<f64> = (0..3)
                .filter(|&i| PUMP_OF_LINK[i] == pump)
                .map(|i| h.valves[i].bypass_area_m2)
                .collect();
            if h.circuit == crate::params::CircuitVariant::Production {
                let c = &h.confluence;
                a.push(if pump == 0 {
                    c.arm.bypass_area_m2
                } else {
                    c.boom.bypass_area_m2
                });
            }
            let a_bp = series_area(&a);
            let (mut lo, mut hi) = (0.0, h.main_relief.cracking_pa);
            for _ in 0..100 {
                let m = 0.5 * (lo + hi);
                if self.circuit.bypass(a_bp, m).0 < h.pump_standby_flow_m3ps {
                    lo = m
                } else {
                    hi = m
                }
            }
            *pp = 0.5 * (lo + hi);
        }
        p
    }

    /// Overwrites the state (for tests and tools that restore a snapshot). The state is
    /// checked like the result of a step; a cylinder marked stuck with a non-zero rate is
    /// taken to be sliding in the direction of its rate.
    pub fn set_state(&mut self, s: PlantState) -> Result<(), StepError> {
        let x = s.pack();
        self.check(&x, s.time_s)?;
        self.state = PlantState {
            friction: s.consistent_modes(),
            ..s
        };
        Ok(())
    }

    /// Current state.
    pub fn state(&self) -> &PlantState {
        &self.state
    }

    /// Parameters in use.
    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// Rigid-body model.
    pub fn front(&self) -> &RigidFront {
        &self.front
    }

    /// Cylinder geometry.
    pub fn linkage(&self) -> &Linkage {
        &self.linkage
    }

    /// Substeps per control period: with `integrator.substeps = 0` (the default) the
    /// ceiling, the number the stiffest state needs ([`Self::stable_substeps`]); each
    /// substep is then chosen from the state ([`Self::stiffness_at`]), usually far fewer
    /// per control period (the default plant: 2 at rest, ~7 in motion, 43 at the ceiling).
    /// Each substep but the last of a control period is at least half the ceiling's while
    /// the state's bound stays under the ceiling's. The ceiling leaves out the bulk
    /// modulus' air term (it grows with the net flow into a chamber at a few bar) and the
    /// soil contact (it grows with the contact force); a state stiffer than the ceiling
    /// gets the shortest substep the plant allows, the control period over
    /// `2 substeps + 1`, so a control period never takes more than `2 substeps + 1`.
    /// Otherwise the fixed number set by `integrator.substeps`.
    pub fn substeps(&self) -> u32 {
        self.substeps
    }

    /// Substeps taken since the plant was built (all control steps), for benchmarks.
    pub fn substeps_taken(&self) -> u64 {
        self.substeps_taken
    }

    /// The number of equal substeps the plant would split a control period into from the
    /// state `s` under command `u` (the first substep's length is the control period over
    /// it): [`Self::substeps`] if they are fixed.
    pub fn substeps_at(&self, s: &PlantState, u: &[f64; 3]) -> u32 {
        if self.params.integrator.substeps != 0 {
            return self.substeps;
        }
        let x = s.pack();
        let sq = joint_sin_cos(&x);
        let mut o = Outputs::default();
        let k1 = self.derivative::<false>(&x, &sq, u, &s.friction, &mut o).0;
        Self::substeps_for(self.control_period(), self.stiffness_at(&x, &sq, &k1, u))
    }

    /// Equal substeps for the time `rem` at stiffness `lam` (1/s).
    #[inline(always)]
    fn substeps_for(rem: f64, lam: f64) -> u32 {
        ((rem * lam / RK4_STEP_BOUND).ceil() as u32).max(1)
    }

    /// Control period, s.
    pub fn control_period(&self) -> f64 {
        self.params.integrator.control_period_s
    }

    /// Replaces the soil surface (`None` = free space) without touching the state.
    pub fn set_soil(&mut self, soil: Option<SoilParams>) -> Result<(), ParamError> {
        let mut p = self.params.clone();
        p.soil = soil;
        p.validate()?;
        self.prep = Prepared::new(&p);
        self.params = p;
        Ok(())
    }

    /// The stiffest eigenvalue magnitudes of the model, 1/s, with names: the bound that
    /// sets the substep. Pressure modes are `beta g (1/V1 + 1/V2)` with `g` the largest
    /// conductance connected to the volume (orifice in its laminar band, relief gain);
    /// mechanical modes use the smallest effective piston mass over the joint ranges.
    /// The first three are the single metering, confluence and regeneration paths at
    /// their worst case (every spool fully open, every chamber at its dead volume: the
    /// rule of the fixed 24 substeps before the substep was chosen from the state); the
    /// last is the bound of [`Self::stiffness_at`] over all states, all paths together.
    pub fn stiffness_report(&self) -> Vec<(&'static str, f64)> {
        let dead = self
            .params
            .actuators
            .cylinders()
            .map(|c| [c.head_dead_volume_m3, c.rod_dead_volume_m3]);
        let [lam_in, lam_regen, lam_out] = self.path_modes(dead);
        let mut report = vec![
            ("chamber+line through open meter-in orifice(s)", lam_in),
            (
                "head and rod chambers through the regeneration passage",
                lam_regen,
            ),
            ("chamber through open meter-out orifice", lam_out),
        ];
        report.extend(self.fixed_modes());
        report.push((
            "pressure network, all paths together (Gershgorin bound over all states)",
            self.rule.worst,
        ));
        report
    }

    /// The single-path modes (meter-in with the confluence, regeneration, meter-out) of
    /// the three links with every spool fully open, at chamber volumes `vol` (head, rod),
    /// m^3, 1/s. A confluence's two meter-in paths (conductances `g1`, `g2`) from the two
    /// pump lines into one head chamber give `beta (max(g1, g2) / V_line + (g1 + g2) / V)`,
    /// the symmetric mode `beta g (1/V_line + 2/V)` for equal paths.
    fn path_modes(&self, vol: [[f64; 2]; 3]) -> [f64; 3] {
        let f = [1.0; 3];
        let h = &self.params.hydraulics;
        let bg = h.bulk_modulus_pa * self.circuit.max_conductance(1.0);
        let inv_vline = 1.0 / h.pump_line_volume_m3;
        let paths = &self.prep.paths;
        let series = |a: f64, b: f64| a * b / (a * a + b * b).sqrt();
        let mut lam = [0.0f64; 3];
        for i in 0..3 {
            let v = &h.valves[i];
            let [vh, vr] = vol[i];
            for d in 0..2 {
                let extend = d == 1;
                let (v_in, v_out) = if extend { (vh, vr) } else { (vr, vh) };
                let g_in = series(v.meter_in_area_m2 * f[i], paths.meter_in[i][d]);
                let conf = paths.production && extend && (i == BOOM || i == ARM);
                let g_c = if conf {
                    let k = if i == BOOM { 0 } else { 1 };
                    let a = paths.confluence_shapes[k].v.meter_in_area_m2;
                    series(a * f[i], paths.confluence[k])
                } else {
                    0.0
                };
                lam[0] = lam[0].max(bg * (g_in.max(g_c) * inv_vline + (g_in + g_c) / v_in));
                let g_out = series(v.meter_out_area_m2 * f[i], paths.meter_out[i][d]);
                lam[2] = lam[2].max(bg * g_out / v_out);
                let regen = (i == BOOM && !extend) || (i == ARM && extend);
                if paths.production && regen {
                    let (a_rg, k) = if i == BOOM {
                        (h.regeneration.boom_area_m2, 0)
                    } else {
                        (h.regeneration.arm_area_m2, 1)
                    };
                    let g = series(a_rg * f[i], paths.regeneration[k]);
                    lam[1] = lam[1].max(bg * g * (1.0 / vh + 1.0 / vr));
                }
            }
        }
        lam
    }

    /// The modes of [`Self::stiffness_report`] that the substep rule takes at their
    /// worst case whatever the state, 1/s, with names.
    fn fixed_modes(&self) -> Vec<(&'static str, f64)> {
        let h = &self.params.hydraulics;
        let c = &self.circuit;
        let beta = h.bulk_modulus_pa;
        let vline = h.pump_line_volume_m3;
        let mut lam_relief: f64 = 0.0;
        let mut lam_bypass: f64 = 0.0;
        for (i, cyl) in self.params.actuators.cylinders().iter().enumerate() {
            let v = &h.valves[i];
            let vmin = cyl.head_dead_volume_m3.min(cyl.rod_dead_volume_m3);
            lam_relief = lam_relief.max(beta * h.port_relief.gain_m3pspa / vmin);
            lam_bypass = lam_bypass.max(beta * c.max_conductance(v.bypass_area_m2) / vline);
        }
        lam_relief = lam_relief.max(beta * h.main_relief.gain_m3pspa / vline);
        let m_eff = self.m_eff;
        let act = &self.params.actuators;
        let mut lam_fric: f64 = 0.0;
        let mut lam_stop: f64 = 0.0;
        let mut lam_hyd: f64 = 0.0;
        for (i, cyl) in act.cylinders().iter().enumerate() {
            // Seal viscous friction; the stick state constrains a joint instead of adding
            // a stiff near-zero-speed damper, and Coulomb friction has no derivative.
            lam_fric = lam_fric.max(cyl.viscous_friction_nspm / m_eff[i]);
            lam_stop = lam_stop.max(
                (act.end_stop_stiffness_npm / m_eff[i]).sqrt()
                    + act.end_stop_damping_nspm / m_eff[i],
            );
            let k_hyd = beta
                * (self.areas[i][0].powi(2) / cyl.head_dead_volume_m3
                    + self.areas[i][1].powi(2) / cyl.rod_dead_volume_m3);
            lam_hyd = lam_hyd.max((k_hyd / m_eff[i]).sqrt());
        }
        let p = &self.params.pilot;
        vec![
            ("pump line through open centre bypass", lam_bypass),
            ("relief valves", lam_relief),
            ("cylinder seal viscous friction", lam_fric),
            ("end stops", lam_stop),
            ("hydraulic spring (oil column)", lam_hyd),
            ("main spool", p.spool_natural_frequency_radps),
        ]
    }

    /// Sets the constants of the state-dependent substep rule.
    fn init_substep_rule(&mut self) {
        let h = &self.params.hydraulics;
        let fixed = self.fixed_modes();
        let mode = |name: &str| fixed.iter().find(|(n, _)| *n == name).map_or(0.0, |m| m.1);
        let floor = mode("cylinder seal viscous friction")
            .max(mode("hydraulic spring (oil column)"))
            .max(mode("main spool"));
        let stop = mode("end stops");
        let beta = h.bulk_modulus_pa;
        let mut rule = SubstepRule {
            beta,
            c_g: self.circuit.max_conductance(1.0),
            d_line: beta / h.pump_line_volume_m3,
            floor,
            stop,
            worst: 0.0,
            h_max: 0.0,
        };
        self.rule = rule;
        // Over all states: each spool in one direction with its stroke in cells, the
        // opening at a cell's outer edge and the bypass at its inner edge (the one grows,
        // the other shrinks with |x|), every chamber at its dead volume, every relief and
        // make-up open.
        let dead = self
            .params
            .actuators
            .cylinders()
            .map(|c| [beta / c.head_dead_volume_m3, beta / c.rod_dead_volume_m3]);
        let edges = [0.0, 0.2, 0.4, 0.6, 0.8, 1.0];
        let cells = edges.len() - 1;
        let mut worst: f64 = 0.0;
        for combo in 0..(2 * cells).pow(3) {
            let pick = |i: usize| (combo / (2 * cells).pow(i as u32)) % (2 * cells);
            let mut e = Envelope {
                opening: [0.0; 3],
                dirs: [[false; 2]; 3],
                bypass_x: [0.0; 3],
                conf_bypass_x: [0.0; 2],
                d: dead,
                relief: [[true; 2]; 3],
                makeup: [[true; 2]; 3],
                main_relief: [true; 2],
                stop: true,
                air: [0.0; 8],
            };
            for i in 0..3 {
                let (cell, dir) = (pick(i) % cells, pick(i) / cells);
                e.opening[i] = self.prep.valves[i].opening(edges[cell + 1]);
                e.bypass_x[i] = edges[cell];
                e.dirs[i][dir] = true;
                if i < 2 {
                    e.conf_bypass_x[i] = if dir == 1 { edges[cell] } else { 0.0 };
                }
            }
            worst = worst.max(self.envelope_bound(&e));
        }
        rule.worst = worst;
        // The longest substep any state can get: at the least stiffness of the pressure
        // network (every spool at neutral, chambers at their largest volumes, no relief);
        // bounded below by the fixed modes.
        let largest = self.params.actuators.cylinders().map(|c| {
            let [aa, ab] = [c.head_area(), c.rod_area()];
            [
                beta / (c.head_dead_volume_m3 + aa * c.stroke_m),
                beta / (c.rod_dead_volume_m3 + ab * c.stroke_m),
            ]
        });
        let calm = Envelope {
            opening: [0.0; 3],
            dirs: [[false; 2]; 3],
            bypass_x: [1.0; 3],
            conf_bypass_x: [1.0; 2],
            d: largest,
            relief: [[false; 2]; 3],
            makeup: [[false; 2]; 3],
            main_relief: [false; 2],
            stop: false,
            air: [0.0; 8],
        };
        rule.h_max = (RK4_STEP_BOUND / self.envelope_bound(&calm)).min(self.control_period());
        self.rule = rule;
    }

    /// An upper bound on the stiffest mode at the state `x` and over the next substep
    /// (joint sines and cosines `sq`, derivative `k1` there), 1/s: [`Self::envelope_bound`]
    /// of what the spools, pistons and pressures can reach within the longest substep
    /// (`h_max`): spool travel `|v| h + |a| h^2` from the present rate and acceleration,
    /// piston travel likewise, a relief or make-up counted as open within
    /// `2 h |dp/dt| + 10 bar` of its cracking pressure.
    #[inline(always)]
    fn stiffness_at(
        &self,
        x: &[f64; N_STATES],
        sq: &[(f64, f64); 3],
        k1: &[f64; N_STATES],
        u: &[f64; 3],
    ) -> f64 {
        let r = &self.rule;
        let hp = &self.params.hydraulics;
        let h = r.h_max;
        let (l, jac) = self.linkage.piston_geom3(sq);
        let near = |p: f64, rate: f64, crack: f64| p + 2.0 * h * rate.abs() + 1e6 > crack;
        let mut e = Envelope {
            opening: [0.0; 3],
            dirs: [[false; 2]; 3],
            bypass_x: [0.0; 3],
            conf_bypass_x: [0.0; 2],
            d: [[0.0; 2]; 3],
            relief: [[false; 2]; 3],
            makeup: [[false; 2]; 3],
            main_relief: [0, 1]
                .map(|j| near(x[ix::PP + j], k1[ix::PP + j], hp.main_relief.cracking_pa)),
            stop: false,
            air: [0.0; 8],
        };
        let mut vol = [0.0; 6];
        // The air term `(d beta / dp) q / V` with the largest slope over the pressures the
        // node can reach in the substep and twice its present `q / V = (dp/dt) / beta`.
        let c = &self.circuit;
        let air = |i: usize| {
            let rate = k1[i].abs();
            let qv = 2.0 * rate / c.bulk_modulus(x[i]);
            let reach = 2.0 * h * rate;
            c.bulk_modulus_slope_max(x[i] - reach, x[i] + reach) * qv
        };
        e.air = [
            air(ix::PP),
            air(ix::PP + 1),
            air(ix::PA),
            air(ix::PA + 1),
            air(ix::PA + 2),
            air(ix::PB),
            air(ix::PB + 1),
            air(ix::PB + 2),
        ];
        for (i, cyl) in self.params.actuators.cylinders().iter().enumerate() {
            let xs = x[ix::X + i];
            // The spool's acceleration changes at most by `w^2 (|dp/dt| + |v|)` per
            // second (the pilot pressure's rate at most `|u - p| / tau`).
            let (v, a) = (x[ix::V + i], k1[ix::V + i]);
            let jerk = self.prep.spool_w2
                * ((u[i] - x[ix::PILOT + i]).abs() * self.prep.inv_eppr_tau + v.abs());
            let reach = v.abs() * h + (a.abs() + jerk * h) * h * h;
            e.opening[i] = self.prep.valves[i].opening(xs.abs() + reach);
            e.dirs[i] = [xs - reach < 0.0, xs + reach > 0.0];
            e.bypass_x[i] = (xs.abs() - reach).max(0.0);
            if i < 2 {
                e.conf_bypass_x[i] = (xs - reach).max(0.0);
            }
            let dl = jac[i].abs() * (x[ix::QD + i].abs() * h + k1[ix::QD + i].abs() * h * h);
            let [aa, ab] = self.areas[i];
            let stroke = cyl.stroke_m;
            e.stop |= l[i] - dl <= 0.0 || l[i] + dl >= stroke;
            let lc = l[i].clamp(0.0, stroke);
            vol[i] = cyl.head_dead_volume_m3 + aa * (lc - dl).max(0.0);
            vol[i + 3] = cyl.rod_dead_volume_m3 + ab * (stroke - lc - dl).max(0.0);
            for (k, ix_p) in [ix::PA + i, ix::PB + i].into_iter().enumerate() {
                let (p, rate) = (x[ix_p], k1[ix_p]);
                e.relief[i][k] = near(p, rate, hp.port_relief.cracking_pa);
                e.makeup[i][k] = near(-p, rate, hp.makeup.cracking_pa);
            }
        }
        let [d0, d1] = div2([r.beta; 2], [vol[0], vol[3]]);
        let [d2, d3] = div2([r.beta; 2], [vol[1], vol[4]]);
        let [d4, d5] = div2([r.beta; 2], [vol[2], vol[5]]);
        e.d = [[d0, d1], [d2, d3], [d4, d5]];
        let network = self.envelope_bound(&e);
        match &self.params.soil {
            Some(soil) => network.max(self.contact_bound(soil, x, sq, k1)),
            None => network,
        }
    }

    /// An upper bound on the soil contact modes at the state `x` and over the longest
    /// substep, 1/s ([`Self::contact_modes`] with the penetration, speed and cutting depth
    /// the tip can reach within `h_max`: travel `|v| h + |a| h^2` from the present tip
    /// velocity and the tip acceleration of the joint accelerations in `k1`); zero while
    /// the tip cannot reach the surface or the floor.
    #[inline(always)]
    fn contact_bound(
        &self,
        soil: &SoilParams,
        x: &[f64; N_STATES],
        sq: &[(f64, f64); 3],
        k1: &[f64; N_STATES],
    ) -> f64 {
        let sc = absolute_sin_cos(sq);
        let (tip, tj) = self.front.tip_jacobian(&sc);
        let phid = absolute_rates(&[x[ix::QD], x[ix::QD + 1], x[ix::QD + 2]]);
        let phidd = absolute_rates(&[k1[ix::QD], k1[ix::QD + 1], k1[ix::QD + 2]]);
        let lin = |w: &[f64; 3]| {
            let v = tip_rate(&tj, w);
            (v[0] * v[0] + v[1] * v[1]).sqrt()
        };
        // The centripetal part of the tip acceleration, |phid|^2 times the reach of the
        // links, bounds what the Jacobian's own rate adds.
        let reach_len: f64 = self.front.lengths().iter().sum();
        let centripetal = phid.iter().map(|w| w * w).sum::<f64>() * reach_len;
        let h = self.rule.h_max;
        let speed = lin(&phid);
        let acc = lin(&phidd) + centripetal;
        let travel = speed * h + acc * h * h;
        let depth = soil_depth(soil, self.prep.soil_frame, tip);
        let pen = depth - x[ix::FLOOR];
        if depth + travel <= 0.0 && pen + travel <= 0.0 {
            return 0.0;
        }
        let pen_max = (pen + travel).max(0.0);
        let v_max = speed + acc * h;
        let f_n = soil.stiffness_npm * pen_max + soil.damping_nspm * v_max;
        self.contact_modes(soil, f_n, (depth + travel).max(0.0), v_max, pen_max > 0.0)
    }

    /// The rate bound of the soil contact at a normal support force up to `f_n` (N), a
    /// cutting depth up to `d` (m) and a tip speed up to `v` (m/s), 1/s: with the tip
    /// mobility `m` (1/kg, [`largest_tip_mobility`]), `c m + sqrt(k m)` for the contact's
    /// damping `c` and stiffness `k`, each the sum of the magnitudes of its laws' slopes:
    /// support damping, the friction's and the cutting force's regularised sign
    /// (`mu f_n / v_s`, `2 P / v_s`), the support spring with its friction (`k (1 + mu)`),
    /// the damping's onset over 1 mm (`c v / 1 mm`) and the cutting force's depth slope.
    fn contact_modes(&self, soil: &SoilParams, f_n: f64, d: f64, v: f64, support: bool) -> f64 {
        let vs = soil.friction_smoothing_mps;
        let mu = soil.friction_coefficient;
        let (p, dp) = match &self.prep.cutting {
            Some(t) if d > 0.0 => t.force_bound(
                d,
                soil.cutting_width_m,
                soil.unit_weight_npm3,
                soil.surcharge_pa,
            ),
            _ => (0.0, 0.0),
        };
        let (mut c, mut k) = (2.0 * p / vs, dp);
        if support {
            c += soil.damping_nspm + mu * f_n / vs;
            k += soil.stiffness_npm * (1.0 + mu) + soil.damping_nspm * v / SOIL_DAMPING_ONSET_M;
        }
        let m = self.tip_mobility;
        c * m + (k * m).sqrt()
    }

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
    fn envelope_bound(&self, e: &Envelope) -> f64 {
        let r = &self.rule;
        let hp = &self.params.hydraulics;
        let paths = &self.prep.paths;
        let shapes = &self.prep.valves;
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

    /// Substeps per control period chosen from the stiffest mode over all states: the RK4
    /// stability interval on the negative real axis is |lambda dt| <= 2.785; the substep
    /// keeps |lambda dt| <= 2.5 ([`RK4_STEP_BOUND`]). With `integrator.substeps = 0` the
    /// plant takes this many at most per control period in the worst case; each substep is
    /// chosen from the state ([`Self::stiffness_at`]).
    pub fn stable_substeps(&self) -> u32 {
        let lam = self
            .stiffness_report()
            .iter()
            .map(|(_, l)| *l)
            .fold(0.0, f64::max);
        ((self.control_period() * lam / RK4_STEP_BOUND).ceil() as u32).max(1)
    }

    /// Checks a command.
    pub fn check_command(u: &[f64; 3]) -> Result<(), CommandError> {
        for (i, &v) in u.iter().enumerate() {
            if !v.is_finite() {
                return Err(CommandError::NonFinite {
                    link: LINK_NAMES[i],
                    value: v,
                });
            }
            if v.abs() > 1.0 {
                return Err(CommandError::OutOfRange {
                    link: LINK_NAMES[i],
                    value: v,
                });
            }
        }
        Ok(())
    }

    /// Advances one control period with the command `u` (valve commands in [-1, 1], boom,
    /// arm, bucket) held constant. On error the state is unchanged.
    ///
    /// Classical RK4 with [`Self::substeps`] substeps. The sines and cosines of the joint
    /// angles that the derivative needs are computed with the library `sin_cos` once per
    /// control step and carried from there to each RK4 stage and substep by rotation
    /// through the (small) angle increments ([`crate::lanes`]): within a few ulps of
    /// `sin_cos` of the stage's angles, at a fraction of the cost.
    pub fn step(&mut self, u: &[f64; 3]) -> Result<(), StepError> {
        Self::check_command(u)?;
        let x = self.state.pack();
        let mut modes = self.state.friction;
        let dt = self.control_period() / self.substeps as f64;
        let mut scratch = Outputs::default();
        let sq = [
            x[ix::Q].sin_cos(),
            x[ix::Q + 1].sin_cos(),
            x[ix::Q + 2].sin_cos(),
        ];
        let (k1, holding) = self.derivative_cold(&x, &sq, u, &modes, &mut scratch);
        let mut sub = Substep { x, sq, k1, holding };
        if self.params.integrator.substeps == 0 {
            // Each substep from the state: the remaining time split into equal substeps
            // at the stiffness there, the first of them taken.
            // No substep shorter than the control period over `2 substeps + 1` (the cost
            // bound the server admits a plant by): a state stiffer than the ceiling (the
            // air term at a few bar, an extreme soil contact) takes that substep.
            let mut rem = self.control_period();
            let h_min = rem / (2 * self.substeps + 1) as f64;
            loop {
                let lam = self.stiffness_at(&sub.x, &sub.sq, &sub.k1, u);
                let n = Self::substeps_for(rem, lam);
                self.substeps_taken += 1;
                let h = (rem / n as f64).max(h_min);
                if n == 1 || h >= rem * (1.0 - 1e-12) {
                    self.substep(&mut sub, u, &mut modes, rem, &mut scratch);
                    break;
                }
                self.substep(&mut sub, u, &mut modes, h, &mut scratch);
                rem -= h;
            }
        } else {
            for _ in 0..self.substeps {
                self.substep(&mut sub, u, &mut modes, dt, &mut scratch);
            }
            self.substeps_taken += self.substeps as u64;
        }
        let mut x = sub.x;
        // Decaying states never reach the subnormal range ([`FLUSH_BELOW`]).
        for i in (ix::PILOT..ix::V + 3).chain([ix::FLOOR]) {
            if x[i].abs() < FLUSH_BELOW {
                x[i] = 0.0;
            }
        }
        let t = self.state.time_s;
        self.check(&x, t)?;
        self.state = PlantState {
            friction: modes,
            ..PlantState::unpack(t + self.control_period(), &x)
        };
        Ok(())
    }

    /// One classical RK4 step of length `h` from `x` (sines and cosines `sq`, derivative
    /// `k1` there) with the friction modes held; the new state and its sines and cosines.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn rk4(
        &self,
        x: &[f64; N_STATES],
        sq: &[(f64, f64); 3],
        u: &[f64; 3],
        modes: &[Mode; 3],
        k1: &[f64; N_STATES],
        h: f64,
        scratch: &mut Outputs,
    ) -> ([f64; N_STATES], [(f64, f64); 3]) {
        let half = 0.5 * h;
        let x2 = axpy(x, half, k1);
        let k2 = self
            .derivative::<false>(&x2, &near(sq, x, &x2), u, modes, scratch)
            .0;
        let x3 = axpy(x, half, &k2);
        let k3 = self
            .derivative::<false>(&x3, &near(sq, x, &x3), u, modes, scratch)
            .0;
        let x4 = axpy(x, h, &k3);
        let k4 = self
            .derivative::<false>(&x4, &near(sq, x, &x4), u, modes, scratch)
            .0;
        let mut y = *x;
        for i in 0..N_STATES {
            y[i] += h / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
        }
        // Cavitation: a chamber or line cannot fall below vapour pressure.
        let floor = self.params.hydraulics.vapour_pressure_pa;
        for p in &mut y[ix::PA..ix::EPS] {
            *p = p.max(floor);
        }
        let sy = near(sq, x, &y);
        (y, sy)
    }

    /// [`Self::derivative`] out of line, for the rare paths (events, the first
    /// evaluation of a control step): keeps the hot substep loop small.
    #[inline(never)]
    fn derivative_cold(
        &self,
        x: &[f64; N_STATES],
        sq: &[(f64, f64); 3],
        u: &[f64; 3],
        modes: &[Mode; 3],
        out: &mut Outputs,
    ) -> ([f64; N_STATES], Holding) {
        self.derivative::<false>(x, sq, u, modes, out)
    }

    /// [`Self::rk4`] out of line, for the partial steps up to an event.
    #[allow(clippy::too_many_arguments)]
    #[inline(never)]
    fn rk4_cold(
        &self,
        x: &[f64; N_STATES],
        sq: &[(f64, f64); 3],
        u: &[f64; 3],
        modes: &[Mode; 3],
        k1: &[f64; N_STATES],
        h: f64,
        scratch: &mut Outputs,
    ) -> ([f64; N_STATES], [(f64, f64); 3]) {
        self.rk4(x, sq, u, modes, k1, h, scratch)
    }

    /// One substep of length `dt` with the stick-slip events located inside it.
    ///
    /// The friction modes are held during each RK4 step. After a step, a sliding joint
    /// whose rate changed sign (arrest) or a stuck joint whose holding force passed its
    /// breakaway force (release) marks an event; its time inside the step is found by
    /// linear interpolation (of the rate, or of the holding force's excess over
    /// breakaway), the step is redone up to the earliest event, the event is applied (an
    /// arrest with the impulse that zeroes the joint's rate,
    /// [`RigidFront::arrest_impulse`]; a release into sliding towards the net force), and
    /// the rest of the substep is integrated the same way. At most [`MAX_EVENTS`] are
    /// located per substep; further ones are applied at its end. The derivative at the
    /// end of an accepted step is the next step's `k1` and carries the holding forces, so
    /// a substep without events costs the four evaluations of RK4.
    fn substep(
        &self,
        sub: &mut Substep,
        u: &[f64; 3],
        modes: &mut [Mode; 3],
        dt: f64,
        scratch: &mut Outputs,
    ) {
        let Substep {
            mut x,
            mut sq,
            mut k1,
            mut holding,
        } = *sub;
        let sticks = self.params.switches.friction;
        let mut rem = dt;
        let mut events = 0;
        loop {
            // Releases due now (a command step can push a holding force past breakaway
            // between substeps); one release changes the others' holding forces.
            if sticks {
                for _ in 0..3 {
                    let rel = holding.release();
                    if rel == [0.0; 3] {
                        break;
                    }
                    for i in 0..3 {
                        if rel[i] != 0.0 {
                            modes[i] = Mode::sliding(rel[i]);
                        }
                    }
                    (k1, holding) = self.derivative_cold(&x, &sq, u, modes, scratch);
                }
            }
            let (x1, sq1) = self.rk4(&x, &sq, u, modes, &k1, rem, scratch);
            let (k1n, holding_n) = self.derivative::<false>(&x1, &sq1, u, modes, scratch);
            if !sticks {
                {
                    *sub = Substep {
                        x: x1,
                        sq: sq1,
                        k1: k1n,
                        holding: holding_n,
                    };
                    return;
                }
            }
            // The earliest event in this step, as a fraction of it.
            let mut first: Option<(f64, usize)> = None;
            for i in 0..3 {
                let theta = if modes[i].is_stuck() {
                    match (holding.excess(i), holding_n.excess(i)) {
                        (Some(e0), Some(e1)) if e1 > 0.0 => Some((-e0 / (e1 - e0)).clamp(0.0, 1.0)),
                        _ => None,
                    }
                } else {
                    let (v0, v1) = (x[ix::QD + i], x1[ix::QD + i]);
                    let d = modes[i].direction();
                    (d * v1 <= 0.0).then(|| if d * v0 > 0.0 { v0 / (v0 - v1) } else { 0.0 })
                };
                if let Some(th) = theta {
                    if first.is_none_or(|(t, _)| th < t) {
                        first = Some((th, i));
                    }
                }
            }
            let Some((theta, i)) = first else {
                {
                    *sub = Substep {
                        x: x1,
                        sq: sq1,
                        k1: k1n,
                        holding: holding_n,
                    };
                    return;
                }
            };
            if events >= MAX_EVENTS {
                // Apply what is left at the end of the substep.
                let (mut x1, mut k1n, mut holding_n) = (x1, k1n, holding_n);
                self.arrest_all(&mut x1, &sq1, modes);
                if holding_n.held != modes.map(Mode::is_stuck) {
                    (k1n, holding_n) = self.derivative_cold(&x1, &sq1, u, modes, scratch);
                }
                {
                    *sub = Substep {
                        x: x1,
                        sq: sq1,
                        k1: k1n,
                        holding: holding_n,
                    };
                    return;
                }
            }
            events += 1;
            // Up to the event, then the event.
            let h = theta * rem;
            if h > 0.0 {
                (x, sq) = self.rk4_cold(&x, &sq, u, modes, &k1, h, scratch);
            }
            rem -= h;
            if modes[i].is_stuck() {
                modes[i] = Mode::sliding(holding_n.force[i]);
            } else {
                modes[i] = Mode::Stuck;
                let held = modes.map(Mode::is_stuck);
                let qd = [x[ix::QD], x[ix::QD + 1], x[ix::QD + 2]];
                let v = self
                    .front
                    .arrest_impulse(&absolute_sin_cos(&sq), &qd, held)
                    .unwrap_or([f64::NAN; 3]);
                x[ix::QD..ix::QD + 3].copy_from_slice(&v);
            }
            (k1, holding) = self.derivative_cold(&x, &sq, u, modes, scratch);
            if rem <= 0.0 {
                {
                    *sub = Substep { x, sq, k1, holding };
                    return;
                }
            }
        }
    }

    /// Sticks every sliding joint whose rate has reached zero or reversed, with the
    /// impulse that zeroes their rates.
    fn arrest_all(&self, x: &mut [f64; N_STATES], sq: &[(f64, f64); 3], modes: &mut [Mode; 3]) {
        let mut arrested = false;
        for i in 0..3 {
            let m = friction::arrest(modes[i], x[ix::QD + i]);
            arrested |= m != modes[i];
            modes[i] = m;
        }
        if arrested {
            let held = modes.map(Mode::is_stuck);
            let qd = [x[ix::QD], x[ix::QD + 1], x[ix::QD + 2]];
            let v = self
                .front
                .arrest_impulse(&absolute_sin_cos(sq), &qd, held)
                .unwrap_or([f64::NAN; 3]);
            x[ix::QD..ix::QD + 3].copy_from_slice(&v);
        }
    }

    /// Divergence check: every state finite and inside physical bounds.
    fn check(&self, x: &[f64; N_STATES], t: f64) -> Result<(), StepError> {
        let bad = |what: String| Err(StepError::Diverged { time_s: t, what });
        if let Some(i) = x.iter().position(|v| !v.is_finite()) {
            return bad(format!("state {i} is not finite"));
        }
        for i in 0..3 {
            let [lo, hi] = self.linkage.joint_range(i);
            let q = x[ix::Q + i];
            if self.params.switches.end_stops
                && (q < lo - MAX_OVERTRAVEL || q > hi + MAX_OVERTRAVEL)
            {
                return bad(format!(
                    "{} angle {:.2} deg far outside its range",
                    LINK_NAMES[i],
                    q.to_degrees()
                ));
            }
            if x[ix::QD + i].abs() > MAX_JOINT_RATE {
                return bad(format!("{} rate {:.2} rad/s", LINK_NAMES[i], x[ix::QD + i]));
            }
        }
        let p_max = 3.0
            * self
                .params
                .hydraulics
                .port_relief
                .cracking_pa
                .max(self.params.hydraulics.main_relief.cracking_pa);
        for (k, &p) in x[ix::PA..ix::EPS].iter().enumerate() {
            if p > p_max {
                return bad(format!(
                    "pressure state {k} = {:.1} MPa above 3x relief",
                    p * 1e-6
                ));
            }
        }
        Ok(())
    }

    /// Time derivative of a state under command `u` (the right-hand side the integrator
    /// sees), in the layout of [`PlantState::to_vector`].
    ///
    /// The friction modes are those of `s`, as given and held: this is the right-hand
    /// side of one substep, before any stick or slip event (a joint marked stuck keeps its
    /// rate and gets no acceleration).
    pub fn state_derivative(&self, s: &PlantState, u: &[f64; 3]) -> [f64; N_STATES] {
        let mut o = Outputs::default();
        let x = s.pack();
        self.derivative::<false>(&x, &joint_sin_cos(&x), u, &s.friction, &mut o)
            .0
    }

    /// Derived quantities at the current state (as the derivative sees them) under
    /// command `u`.
    pub fn outputs(&self, u: &[f64; 3]) -> Outputs {
        let mut o = Outputs::default();
        let x = self.state.pack();
        self.derivative::<true>(&x, &joint_sin_cos(&x), u, &self.state.friction, &mut o);
        o
    }

    /// Time derivative of the packed state given the sines and cosines `sq` of the joint
    /// angles: a short sequence of named stages, as in rapier's pipeline. With `DIAG` the
    /// intermediate quantities are written to `out`.
    ///
    /// 1. [`Self::pilot_stage`]: EPPR pressure lag and spring-centred main spools;
    /// 2. [`Self::kinematics_stage`]: piston displacements and rates, absolute angles;
    /// 3. [`Self::valves_and_pumps_stage`]: flows through the main valves, port reliefs
    ///    and centre bypass, the pump lines and regulators;
    /// 4. [`Self::chambers_stage`]: chamber pressure rates and piston pressure forces;
    /// 5. [`Self::friction_and_stops_stage`]: seal and pin friction of sliding cylinders
    ///    and end stops, joint torques;
    /// 6. [`Self::contact_stage`]: soil support, cutting resistance and carried soil,
    ///    generalised forces; soil floor and carried-soil rates;
    /// 7. [`Self::rigid_body_stage`]: joint accelerations of the front with the stuck
    ///    joints held, and their holding forces checked against breakaway.
    ///
    /// `modes` are the friction modes, held for the evaluation. The second result is, for
    /// each stuck cylinder whose holding force exceeds its breakaway force, the direction
    /// (+1 or -1) in which it would start to slide, else 0.
    ///
    /// Square roots and divisions dominate the cost: the constant divisors are
    /// reciprocals prepared in [`Prepared`], and independent roots and divisions are
    /// paired ([`crate::lanes`], bit-identical to scalar operations). The laws are those
    /// of [`crate::hydraulics`] (the `*_split` forms) and [`crate::linkage`].
    #[inline(always)]
    fn derivative<const DIAG: bool>(
        &self,
        x: &[f64; N_STATES],
        sq: &[(f64, f64); 3],
        u: &[f64; 3],
        modes: &[Mode; 3],
        out: &mut Outputs,
    ) -> ([f64; N_STATES], Holding) {
        let mut dx = [0.0; N_STATES];
        self.pilot_stage(x, u, &mut dx);
        let kin = self.kinematics_stage(x, sq);
        let mut force = [0.0; 3];
        if self.params.switches.hydraulics {
            let flows = self.valves_and_pumps_stage::<DIAG>(x, &mut dx, out);
            force = self.chambers_stage(x, &kin, &flows, &mut dx);
        }
        let fric = self.friction_and_stops_stage::<DIAG>(&kin, &force, modes, out);
        let q_ext = self.contact_stage::<DIAG>(x, &kin, &mut dx, out);
        let holding = self.rigid_body_stage::<DIAG>(&kin, &fric, &q_ext, &mut dx, out);
        if DIAG {
            out.piston = kin.l;
            out.piston_rate = kin.ld;
            out.cylinder_force = force;
        }
        (dx, holding)
    }

    /// Stage 1, pilot: EPPR pressure lag towards the command and the spring-centred main
    /// spool driven by the pilot pressure (second order); writes their rates to `dx`.
    #[inline(always)]
    fn pilot_stage(&self, x: &[f64; N_STATES], u: &[f64; 3], dx: &mut [f64; N_STATES]) {
        let k = &self.prep;
        for i in 0..3 {
            let p = x[ix::PILOT + i];
            dx[ix::PILOT + i] = (u[i] - p) * k.inv_eppr_tau;
            let xs = x[ix::X + i];
            let vs = x[ix::V + i];
            dx[ix::X + i] = vs;
            dx[ix::V + i] = k.spool_w2 * (p - xs) - k.spool_2zw * vs;
        }
    }

    /// Stage 2, kinematics: piston displacements, their joint-angle Jacobians and rates
    /// (the three cylinder geometries together), absolute link angles and rates.
    #[inline(always)]
    fn kinematics_stage(&self, x: &[f64; N_STATES], sq: &[(f64, f64); 3]) -> Kinematics {
        let qd = [x[ix::QD], x[ix::QD + 1], x[ix::QD + 2]];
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

    /// Stage 3, valves and pumps: flows through each main valve's metering notches (with
    /// land leakage, lines and return line in series), the production circuit's
    /// confluence and regeneration passages, the port reliefs and make-up checks, into or
    /// out of each chamber; the open-centre bypass chain of each pump in series with its
    /// negative-control orifice; the pump line pressure and swash-plate rates (written to
    /// `dx`) under negative flow control and total horsepower control.
    #[inline(always)]
    fn valves_and_pumps_stage<const DIAG: bool>(
        &self,
        x: &[f64; N_STATES],
        dx: &mut [f64; N_STATES],
        out: &mut Outputs,
    ) -> ChamberFlows {
        let h = &self.params.hydraulics;
        let c = &self.circuit;
        let shapes = &self.prep.valves;
        let paths = &self.prep.paths;
        let p_pump = [x[ix::PP], x[ix::PP + 1]];
        let xs = [x[ix::X], x[ix::X + 1], x[ix::X + 2]];
        let pa = [x[ix::PA], x[ix::PA + 1], x[ix::PA + 2]];
        let pb = [x[ix::PB], x[ix::PB + 1], x[ix::PB + 2]];
        // Open-centre chains: each pump line's `sum 1 / A^2` (infinite once one closes).
        // Pump 1: boom 1, bucket (and arm 2); pump 2: arm 1 (and boom 2). Over a common
        // denominator, one division per pump: `1/a^2 + 1/b^2 + 1/c^2 =
        // (b^2 c^2 + a^2 c^2 + a^2 b^2) / (a^2 b^2 c^2)`.
        let sq = |a: f64| a * a;
        let (a, b, d) = (
            sq(shapes[0].bypass_area(xs[0])),
            sq(shapes[2].bypass_area(xs[2])),
            sq(shapes[1].bypass_area(xs[1])),
        );
        let (num_bp, den_bp) = if paths.production {
            let [b2, a2] = paths.confluence_shapes;
            let c = sq(a2.bypass_area(xs[ARM].max(0.0)));
            let e = sq(b2.bypass_area(xs[BOOM].max(0.0)));
            ([b * c + a * c + a * b, d + e], [a * b * c, d * e])
        } else {
            ([a + b, 1.0], [a * b, d])
        };
        let inv_bp = div2(num_bp, den_bp);
        let bypass_inv = [0, 1].map(|j| {
            if den_bp[j] == 0.0 {
                f64::INFINITY
            } else {
                inv_bp[j]
            }
        });
        let f = [
            shapes[0].opening(xs[0]),
            shapes[1].opening(xs[1]),
            shapes[2].opening(xs[2]),
        ];
        let mut supply = [0.0f64; 2];
        let mut flows = ChamberFlows::default();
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
                a_out *= if paths.production && i == ARM {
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
            let (n_out, d_out) =
                c.series_orifice_split(a_out, paths.meter_out[i][extend as usize], p_out);
            let [q_in, q_out] = root4_div2([n_in, n_out], [d_in, d_out]);
            // Load-check valve: no back-flow from the cylinder into the pump line.
            let q_in = q_in.max(0.0);
            let (q_pa, q_pb, q_at, q_bt) = if extend {
                (q_in, 0.0, 0.0, q_out)
            } else {
                (0.0, q_in, q_out, 0.0)
            };
            let leak = v.leakage_m3pspa;
            let q_pa = q_pa + leak * (pp - pa[i]);
            let q_pb = q_pb + leak * (pp - pb[i]);
            let q_at = q_at + leak * pa[i];
            let q_bt = q_bt + leak * pb[i];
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
        if paths.production {
            // Boom: up, boom 2 joins from pump 2 (load-checked); down, the head side
            // regenerates into the rod side through the spool's check. Arm in: arm 2
            // joins from pump 1, cut by boom-up pilot (boom priority), and the rod side
            // regenerates into the head side.
            let [b2, a2] = paths.confluence_shapes;
            let boom_up = xs[BOOM] > 0.0;
            let (n_b, d_b) = if boom_up {
                c.series_orifice_split(
                    b2.v.meter_in_area_m2 * f[BOOM],
                    paths.confluence[0],
                    p_pump[1] - pa[BOOM],
                )
            } else {
                c.series_orifice_split(
                    h.regeneration.boom_area_m2 * f[BOOM],
                    paths.regeneration[0],
                    pa[BOOM] - pb[BOOM],
                )
            };
            let arm_in = if xs[ARM] > 0.0 { f[ARM] } else { 0.0 };
            let priority = 1.0 - h.confluence.boom_priority * if boom_up { f[BOOM] } else { 0.0 };
            let (n_a, d_a) = c.series_orifice_split(
                a2.v.meter_in_area_m2 * arm_in * priority,
                paths.confluence[1],
                p_pump[0] - pa[ARM],
            );
            let (n_r, d_r) = c.series_orifice_split(
                h.regeneration.arm_area_m2 * arm_in,
                paths.regeneration[1],
                pb[ARM] - pa[ARM],
            );
            let [q_b, q_a] = root4_div2([n_b, n_a], [d_b, d_a]);
            let q_r = (n_r / d_r.sqrt().sqrt()).max(0.0);
            let (q_b, q_a) = (q_b.max(0.0), q_a.max(0.0));
            if boom_up {
                flows.head[BOOM] += q_b;
                supply[1] += q_b;
                if DIAG {
                    out.valve_supply_flow[BOOM] += q_b;
                }
            } else {
                flows.head[BOOM] -= q_b;
                flows.rod[BOOM] += q_b;
            }
            flows.head[ARM] += q_a + q_r;
            flows.rod[ARM] -= q_r;
            supply[0] += q_a;
            if DIAG {
                out.valve_supply_flow[ARM] += q_a;
            }
        }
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
            let eps = x[ix::EPS + j];
            let q_pump = eps * h.pump_max_flow_m3ps;
            let q_relief = Circuit::relief(&h.main_relief, pp);
            (num[j], den[j]) = c.pressure_rate_split(
                pp,
                h.pump_line_volume_m3,
                q_pump - q_bp - supply[j] - q_relief,
            );
            dx[ix::EPS + j] = (c.pump_target(p_nc, p_sum) - eps) * self.prep.inv_pump_tau;
            if DIAG {
                out.pump_flow[j] = q_pump;
                out.bypass_flow[j] = q_bp;
                out.relief_flow[j] = q_relief;
                out.negative_control_pressure[j] = p_nc;
            }
        }
        [dx[ix::PP], dx[ix::PP + 1]] = div2(num, den);
        flows
    }

    /// Stage 4, chambers: pressure rate of each head and rod chamber from its net valve
    /// flow and the piston's displacement flow over its current volume (written to
    /// `dx`); returns the net pressure force on each piston (extending positive), N.
    #[inline(always)]
    fn chambers_stage(
        &self,
        x: &[f64; N_STATES],
        kin: &Kinematics,
        flows: &ChamberFlows,
        dx: &mut [f64; N_STATES],
    ) -> [f64; 3] {
        let c = &self.circuit;
        let mut force = [0.0; 3];
        for (i, cyl) in self.params.actuators.cylinders().iter().enumerate() {
            let pa = x[ix::PA + i];
            let pb = x[ix::PB + i];
            let [aa, ab] = self.areas[i];
            let stroke = cyl.stroke_m;
            let lc = kin.l[i].clamp(0.0, stroke);
            let va = cyl.head_dead_volume_m3 + aa * lc;
            let vb = cyl.rod_dead_volume_m3 + ab * (stroke - lc);
            let (na, da) = c.pressure_rate_split(pa, va, flows.head[i] - aa * kin.ld[i]);
            let (nb, db) = c.pressure_rate_split(pb, vb, flows.rod[i] + ab * kin.ld[i]);
            [dx[ix::PA + i], dx[ix::PB + i]] = div2([na, nb], [da, db]);
            force[i] = pa * aa - pb * ab;
        }
        force
    }

    /// Stage 5, friction and end stops: friction of the sliding cylinders (Stribeck
    /// curve, viscous and pin friction in their mode's direction, [`friction`]) and the
    /// end-of-stroke stops, added to the pressure forces `force` and mapped to joint
    /// torques. A stuck cylinder's friction is the constraint force of the rigid-body
    /// stage; its breakaway force is returned with the torques.
    #[inline(always)]
    fn friction_and_stops_stage<const DIAG: bool>(
        &self,
        kin: &Kinematics,
        force: &[f64; 3],
        modes: &[Mode; 3],
        out: &mut Outputs,
    ) -> Frictions {
        let k = &self.prep;
        let (l, ld, jac) = (&kin.l, &kin.ld, &kin.jac);
        let act = &self.params.actuators;
        let fric_on = self.params.switches.friction;
        let held = if fric_on {
            modes.map(Mode::is_stuck)
        } else {
            [false; 3]
        };
        let mut tau = [0.0; 3];
        let mut breakaway = [0.0; 3];
        let mut ff = [0.0; 3];
        if fric_on {
            // One division per cylinder: a held cylinder needs its pin friction
            // `mu r n |F| / |dl/dq|` (for its breakaway force), a sliding one the Stribeck
            // term plus the pin friction over a common denominator,
            // `((F_s - F_c) |dl/dq| + mu r n |F| (1 + r^2)) / ((1 + r^2) |dl/dq|)`
            // (the law of [`friction::sliding_force`]).
            let mut num = [0.0; 3];
            let mut den = [0.0; 3];
            for i in 0..3 {
                let fr = &k.friction[i];
                let pin_num = fr.pin_lever_m * force[i].abs();
                let ajac = jac[i].abs();
                if held[i] {
                    (num[i], den[i]) = (pin_num, ajac);
                } else {
                    let r = ld[i] * fr.inv_stribeck;
                    let r2p1 = 1.0 + r * r;
                    (num[i], den[i]) = (fr.stribeck_excess_n * ajac + pin_num * r2p1, r2p1 * ajac);
                }
            }
            let [v0, v1] = div2([num[0], num[1]], [den[0], den[1]]);
            let v = [v0, v1, num[2] / den[2]];
            for i in 0..3 {
                let fr = &k.friction[i];
                if held[i] {
                    breakaway[i] = friction::breakaway(fr, v[i]);
                } else {
                    ff[i] = modes[i].direction() * (fr.coulomb_n + v[i]) + fr.viscous_nspm * ld[i];
                }
                if DIAG {
                    out.breakaway_force[i] =
                        friction::breakaway(fr, fr.pin_force(force[i], jac[i]));
                }
            }
        }
        for (i, cyl) in act.cylinders().iter().enumerate() {
            let mut f = force[i];
            if fric_on && !held[i] {
                f -= ff[i];
                if DIAG {
                    out.friction_force[i] = ff[i];
                }
            }
            if self.params.switches.end_stops {
                let k = act.end_stop_stiffness_npm;
                let c = act.end_stop_damping_nspm;
                let stroke = cyl.stroke_m;
                let fs = if l[i] < 0.0 {
                    (-k * l[i] - c * ld[i]).max(0.0)
                } else if l[i] > stroke {
                    -(k * (l[i] - stroke) + c * ld[i]).max(0.0)
                } else {
                    0.0
                };
                f += fs;
                if DIAG {
                    out.end_stop_force[i] = fs;
                }
            }
            tau[i] = jac[i] * f;
        }
        Frictions {
            tau,
            held,
            breakaway,
        }
    }

    /// Stage 6, contact: the soil at the bucket (support below the floor with support
    /// friction, cutting resistance of the layer above the tip after Reece / McKyes
    /// ([`crate::soil`]), the weight of the cut soil carried in the bucket) as generalised
    /// forces on the absolute angles; soil floor and carried-soil rates written to `dx`.
    #[inline(always)]
    fn contact_stage<const DIAG: bool>(
        &self,
        x: &[f64; N_STATES],
        kin: &Kinematics,
        dx: &mut [f64; N_STATES],
        out: &mut Outputs,
    ) -> [f64; 3] {
        if let Some(soil) = &self.params.soil {
            self.soil_forces::<DIAG>(soil, x, &kin.sc, &kin.phid, dx, out)
        } else {
            if DIAG {
                out.tip = self.front.tip_jacobian(&kin.sc).0;
            }
            [0.0; 3]
        }
    }

    /// The soil forces of [`Self::contact_stage`].
    #[inline(always)]
    fn soil_forces<const DIAG: bool>(
        &self,
        soil: &SoilParams,
        x: &[f64; N_STATES],
        sc: &[(f64, f64); 3],
        phid: &[f64; 3],
        dx: &mut [f64; N_STATES],
        out: &mut Outputs,
    ) -> [f64; 3] {
        let (tip, tj) = self.front.tip_jacobian(sc);
        let tipd = tip_rate(&tj, phid);
        let (sa, ca) = self.prep.soil_frame;
        let n = [-sa, ca];
        let t = [ca, sa];
        let depth = soil_depth(soil, self.prep.soil_frame, tip);
        let vn = n[0] * tipd[0] + n[1] * tipd[1];
        let vt = t[0] * tipd[0] + t[1] * tipd[1];
        let floor = x[ix::FLOOR];
        let mut f = [0.0; 2];
        // Support: spring-damper on penetration below the floor, Coulomb friction.
        let pen = depth - floor;
        let z = vt / soil.friction_smoothing_mps;
        let sgn = z / (1.0 + z * z).sqrt();
        if pen > 0.0 {
            let fn_ = (soil.stiffness_npm * pen
                - soil.damping_nspm * vn * pen / (pen + SOIL_DAMPING_ONSET_M))
                .max(0.0);
            let ft = -soil.friction_coefficient * fn_ * sgn;
            f = [fn_ * n[0] + ft * t[0], fn_ * n[1] + ft * t[1]];
        }
        // Cutting: the layer between the surface and the tip, against the cutting direction
        // and (for beta + delta < 90 deg) into the soil.
        if let (Some(table), true) = (&self.prep.cutting, depth > 0.0) {
            // Cutting face: from the tip towards the bucket pin, i.e. minus the bucket line.
            let (s3, c3) = sc[2];
            let face_t = -(t[0] * c3 + t[1] * s3) * sgn.signum();
            let face_n = -(n[0] * c3 + n[1] * s3);
            // Rake angle between the face and the surface behind the cut.
            let beta = face_n.atan2(-face_t);
            let (h, v) = table.force(
                beta,
                depth,
                soil.cutting_width_m,
                soil.unit_weight_npm3,
                soil.surcharge_pa,
            );
            let fc = [
                -h * sgn * t[0] - v * sgn.abs() * n[0],
                -h * sgn * t[1] - v * sgn.abs() * n[1],
            ];
            f = [f[0] + fc[0], f[1] + fc[1]];
            if DIAG {
                out.cutting_force = fc;
                out.rake_angle = beta;
            }
        }
        let mut q = [0.0; 3];
        for j in 0..3 {
            q[j] = f[0] * tj[j][0] + f[1] * tj[j][1];
        }
        // The floor under the tip becomes the tip's depth (or the surface) as the tip moves
        // along by one cut length; the cut layer goes into the bucket until it is full.
        // Ground with no unit weight (hard ground) is not cut.
        let carried = x[ix::CARRY];
        if self.prep.cutting.is_some() {
            let cut = depth.max(0.0);
            let speed = vt.abs();
            dx[ix::FLOOR] = (cut - floor) * speed * self.prep.inv_cut_length;
            // Soil enters the bucket only when the tip moves towards the opening (the
            // bucket frame's -y side; the bowl and its mass are on +y); moving back, the
            // bucket's shell plows through the trench.
            let (s3, c3) = sc[2];
            let towards_opening = vt * (t[0] * s3 - t[1] * c3) > 0.0;
            if towards_opening && carried * soil.swell_factor < soil.bucket_capacity_m3 {
                dx[ix::CARRY] = soil.cutting_width_m * cut * speed;
            }
        }
        // Weight of the carried soil at the bucket's payload point (bucket frame
        // `payload_com_m`): Q_j = F . d r / d phi_j with F = (0, -W).
        if carried > 0.0 {
            let w = soil.unit_weight_npm3 * carried;
            let [px, py] = self.params.mechanics.payload_com_m;
            let len = self.front.lengths();
            let (s3, c3) = sc[2];
            q[0] -= w * len[0] * sc[0].1;
            q[1] -= w * len[1] * sc[1].1;
            q[2] -= w * (c3 * px - s3 * py);
        }
        if DIAG {
            out.contact_force = f;
            out.penetration = depth.max(0.0);
            out.tip_rate = tipd;
            out.tip = tip;
        }
        q
    }

    /// Stage 7, rigid body: joint accelerations of the front under the joint torques and
    /// the generalised soil forces `q_ext`, the stuck joints held at zero acceleration
    /// (written to `dx` with the joint rates); returns, for each stuck joint whose holding
    /// friction force exceeds its breakaway force, the direction it would slide in.
    #[inline(always)]
    fn rigid_body_stage<const DIAG: bool>(
        &self,
        kin: &Kinematics,
        fric: &Frictions,
        q_ext: &[f64; 3],
        dx: &mut [f64; N_STATES],
        out: &mut Outputs,
    ) -> Holding {
        let (qdd, hold) = self
            .front
            .accelerations_held(&kin.sc, &kin.phid, &fric.tau, q_ext, fric.held)
            .unwrap_or(([f64::NAN; 3], [0.0; 3]));
        dx[ix::Q..ix::Q + 3].copy_from_slice(&kin.qd);
        dx[ix::QD..ix::QD + 3].copy_from_slice(&qdd);
        let mut holding = Holding {
            force: [0.0; 3],
            breakaway: fric.breakaway,
            held: fric.held,
        };
        for (i, (&h, &jac)) in hold.iter().zip(&kin.jac).enumerate() {
            if fric.held[i] {
                // tau_hold = -jac F_hold: the friction force (opposing extension) that holds.
                holding.force[i] = -h / jac;
                if DIAG {
                    out.friction_force[i] = holding.force[i];
                }
            }
        }
        holding
    }

    /// Sensor readings at the current state: resolver-quantised angles (with optional
    /// Gaussian noise drawn from `rng`), piston displacements computed from them through
    /// the cylinder geometry, and pressures (with optional noise).
    pub fn measure<R: Rng + ?Sized>(&self, rng: &mut R) -> Measurement {
        let s = &self.params.sensors;
        let res = 2.0 * std::f64::consts::PI / (1u64 << s.resolver_bits) as f64;
        let mut q = self.state.mech.q;
        if s.angle_noise_rad > 0.0 {
            let n = Normal::new(0.0, s.angle_noise_rad).expect("validated sigma");
            for v in &mut q {
                *v += n.sample(rng);
            }
        }
        let q = q.map(|v| (v / res).round() * res);
        let piston = [0, 1, 2].map(|i| self.linkage.piston_geom(i, q[i]).map_or(f64::NAN, |g| g.0));
        let mut m = Measurement {
            q,
            piston,
            p_head: self.state.hyd.p_head,
            p_rod: self.state.hyd.p_rod,
            p_pump: self.state.hyd.p_pump,
        };
        if s.pressure_noise_pa > 0.0 {
            let n = Normal::new(0.0, s.pressure_noise_pa).expect("validated sigma");
            for v in m
                .p_head
                .iter_mut()
                .chain(m.p_rod.iter_mut())
                .chain(m.p_pump.iter_mut())
            {
                *v += n.sample(rng);
            }
        }
        m
    }

    /// Resolver resolution, rad per count.
    pub fn resolver_resolution(&self) -> f64 {
        2.0 * std::f64::consts::PI / (1u64 << self.params.sensors.resolver_bits) as f64
    }
}

/// Sines and cosines of the joint angles of state `to` from those (`sq`) of the nearby
/// state `from` ([`sin_cos_near`]).
#[inline(always)]
fn near(sq: &[(f64, f64); 3], from: &[f64; N_STATES], to: &[f64; N_STATES]) -> [(f64, f64); 3] {
    let q = ix::Q;
    [
        sin_cos_near(sq[0], from[q], to[q]),
        sin_cos_near(sq[1], from[q + 1], to[q + 1]),
        sin_cos_near(sq[2], from[q + 2], to[q + 2]),
    ]
}

/// The smallest effective piston mass of each cylinder over a grid of postures, kg (for
/// the mechanical modes of [`Plant::stiffness_report`]).
fn smallest_piston_masses(front: &RigidFront, linkage: &Linkage) -> [f64; 3] {
    let mut m_eff = [f64::INFINITY; 3];
    let r = [0, 1, 2].map(|i| linkage.joint_range(i));
    let n = 6;
    for a in 0..=n {
        for b in 0..=n {
            for k in 0..=n {
                let f = |i: usize, t: usize| r[i][0] + (r[i][1] - r[i][0]) * t as f64 / n as f64;
                let q = [f(0, a), f(1, b), f(2, k)];
                let Some(minv) = front.joint_mass_matrix(&q).try_inverse() else {
                    continue;
                };
                for i in 0..3 {
                    let (_, j) = linkage.piston_geom(i, q[i]).unwrap_or((0.0, 1.0));
                    m_eff[i] = m_eff[i].min(1.0 / (j * j * minv[(i, i)]));
                }
            }
        }
    }
    m_eff
}

/// The largest tip mobility `trace(J M^-1 J^T)` of the front (J the tip Jacobian and M
/// the mass matrix, both in absolute angles) over a grid of postures, times 1.25 for the
/// postures between the grid points (estimated: the trace varies by less than 10 %
/// between neighbouring points of the 7^3 grid), 1/kg. It bounds the largest
/// eigenvalue of the mobility, so `c * mobility` bounds the rate of a contact damping
/// `c` (N s/m) at the tip, and `k * mobility` the square of a contact stiffness `k`'s.
fn largest_tip_mobility(front: &RigidFront, linkage: &Linkage) -> f64 {
    let r = [0, 1, 2].map(|i| linkage.joint_range(i));
    let n = 6;
    let mut worst: f64 = 0.0;
    for a in 0..=n {
        for b in 0..=n {
            for k in 0..=n {
                let f = |i: usize, t: usize| r[i][0] + (r[i][1] - r[i][0]) * t as f64 / n as f64;
                let q = [f(0, a), f(1, b), f(2, k)];
                let sc = absolute_sin_cos(&q.map(f64::sin_cos));
                let Some(minv) = front.dynamics(&sc, &[0.0; 3]).mass.try_inverse() else {
                    continue;
                };
                let (_, jac) = front.tip_jacobian(&sc);
                let mut tr = 0.0;
                for (j, jj) in jac.iter().enumerate() {
                    for (l, jl) in jac.iter().enumerate() {
                        tr += minv[(j, l)] * (jj[0] * jl[0] + jj[1] * jl[1]);
                    }
                }
                worst = worst.max(tr);
            }
        }
    }
    1.25 * worst
}

/// The tip velocity (base frame, m/s) of the absolute angle rates `w` through the tip
/// Jacobian `tj` ([`RigidFront::tip_jacobian`]).
#[inline(always)]
fn tip_rate(tj: &[[f64; 2]; 3], w: &[f64; 3]) -> [f64; 2] {
    [
        tj[0][0] * w[0] + tj[1][0] * w[1] + tj[2][0] * w[2],
        tj[0][1] * w[0] + tj[1][1] * w[1] + tj[2][1] * w[2],
    ]
}

/// Depth of the point `tip` below the soil surface (`soil.point_m`, incline with sine
/// and cosine `frame`), m.
#[inline(always)]
fn soil_depth(soil: &SoilParams, frame: (f64, f64), tip: [f64; 2]) -> f64 {
    let (sa, ca) = frame;
    let n = [-sa, ca];
    -(n[0] * (tip[0] - soil.point_m[0]) + n[1] * (tip[1] - soil.point_m[1]))
}

/// Sines and cosines of the joint angles of a packed state.
fn joint_sin_cos(x: &[f64; N_STATES]) -> [(f64, f64); 3] {
    [
        x[ix::Q].sin_cos(),
        x[ix::Q + 1].sin_cos(),
        x[ix::Q + 2].sin_cos(),
    ]
}

#[inline(always)]
fn axpy(x: &[f64; N_STATES], h: f64, k: &[f64; N_STATES]) -> [f64; N_STATES] {
    let mut y = *x;
    for i in 0..N_STATES {
        y[i] += h * k[i];
    }
    y
}

#[cfg(test)]
mod tests {
    //! The derivative against a plain transcription of the model from the reference
    //! element laws ([`crate::hydraulics`] `orifice`, `metering_areas`, `bypass_area`,
    //! `Circuit::bypass`, `pressure_rate`; `Linkage::piston_geom_sc`; Kane's sums).
    use super::*;
    use crate::hydraulics::{bypass_area, metering_areas};
    use crate::params::{CircuitVariant, ValveParams, BUCKET};
    use rand::SeedableRng;

    fn derivative_reference(
        p: &Plant,
        x: &[f64; N_STATES],
        u: &[f64; 3],
        modes: &[Mode; 3],
        out: &mut Outputs,
    ) -> ([f64; N_STATES], [f64; 3]) {
        const DIAG: bool = true;
        let this = p;
        let mut dx = [0.0; N_STATES];
        let q = [x[ix::Q], x[ix::Q + 1], x[ix::Q + 2]];
        let qd = [x[ix::QD], x[ix::QD + 1], x[ix::QD + 2]];

        // Stage 1: pilot stage (EPPR pressure lag, spring-centred spool).
        let pil = &this.params.pilot;
        let w = pil.spool_natural_frequency_radps;
        for i in 0..3 {
            let p = x[ix::PILOT + i];
            dx[ix::PILOT + i] = (u[i] - p) / pil.eppr_time_constant_s;
            let xs = x[ix::X + i];
            let vs = x[ix::V + i];
            dx[ix::X + i] = vs;
            dx[ix::V + i] = w * w * (p - xs) - 2.0 * pil.spool_damping_ratio * w * vs;
        }

        // Stage 2: cylinder kinematics.
        let sq = [q[0].sin_cos(), q[1].sin_cos(), q[2].sin_cos()];
        let mut l = [0.0; 3];
        let mut jac = [0.0; 3];
        for i in 0..3 {
            let (li, ji) = this.linkage.piston_geom_sc(i, sq[i]).unwrap_or((0.0, 1e-3));
            l[i] = li;
            jac[i] = ji;
        }
        let ld = [jac[0] * qd[0], jac[1] * qd[1], jac[2] * qd[2]];

        // Stage 3: hydraulic circuit (valves, chambers, pumps).
        let mut force = [0.0; 3];
        if this.params.switches.hydraulics {
            force = hydraulics_reference(this, x, &l, &ld, &mut dx, out);
        }

        // Stage 4: friction and end stops, as piston forces.
        let act = &this.params.actuators;
        let fric_on = this.params.switches.friction;
        let mut f_piston = [0.0; 3];
        let mut breakaway = [0.0; 3];
        let mut stuck = [false; 3];
        for (i, cyl) in act.cylinders().iter().enumerate() {
            let mut f = force[i];
            if fric_on {
                // Pins: Coulomb torque mu r n |F| of the pins carrying the cylinder force.
                let pin_torque = act.pin_friction_coefficient
                    * act.pin_radius_m[i]
                    * act.pin_rotation_per_joint[i]
                    * force[i].abs();
                let pin = pin_torque / jac[i].abs();
                breakaway[i] = cyl.static_friction_n + pin;
                out.breakaway_force[i] = breakaway[i];
                stuck[i] = modes[i] == Mode::Stuck;
                if !stuck[i] {
                    let dir = if modes[i] == Mode::Extending {
                        1.0
                    } else {
                        -1.0
                    };
                    let v = ld[i];
                    let seal = cyl.coulomb_friction_n
                        + (cyl.static_friction_n - cyl.coulomb_friction_n)
                            / (1.0 + (v / cyl.stribeck_velocity_mps).powi(2));
                    let ff = dir * (seal + pin) + cyl.viscous_friction_nspm * v;
                    f -= ff;
                    out.friction_force[i] = ff;
                }
            }
            if this.params.switches.end_stops {
                // One-sided spring-damper on the penetration past either stroke end.
                let (pen, pen_rate, outward) = if l[i] < 0.0 {
                    (-l[i], -ld[i], 1.0)
                } else if l[i] > cyl.stroke_m {
                    (l[i] - cyl.stroke_m, ld[i], -1.0)
                } else {
                    (0.0, 0.0, 0.0)
                };
                let fs = outward
                    * (act.end_stop_stiffness_npm * pen + act.end_stop_damping_nspm * pen_rate)
                        .max(0.0);
                f += fs;
                out.end_stop_force[i] = fs;
            }
            f_piston[i] = f;
        }
        let tau_joint = [
            jac[0] * f_piston[0],
            jac[1] * f_piston[1],
            jac[2] * f_piston[2],
        ];

        // Stage 5: soil, as generalised forces in joint space from the tip's and the
        // payload point's partial derivatives with respect to the joint angles.
        let phi = crate::mechanics::absolute_angles(&q);
        let t_mat = nalgebra::Matrix3::new(1.0, 0.0, 0.0, 1.0, -1.0, 0.0, 1.0, -1.0, -1.0);
        let len = this.front.lengths();
        // d tip / d phi_j and d (payload point) / d phi_j.
        let e_perp = |a: f64| [-a.sin(), a.cos()];
        let mut dtip_dq = [[0.0; 2]; 3];
        let mut dpay_dq = [[0.0; 2]; 3];
        let [px, py] = this.params.mechanics.payload_com_m;
        let dpay_dphi2 = [
            -phi[2].sin() * px - phi[2].cos() * py,
            phi[2].cos() * px - phi[2].sin() * py,
        ];
        for k in 0..3 {
            for j in 0..3 {
                let ep = e_perp(phi[j]);
                for c in 0..2 {
                    dtip_dq[k][c] += len[j] * ep[c] * t_mat[(j, k)];
                    let dp = if j < 2 { len[j] * ep[c] } else { dpay_dphi2[c] };
                    dpay_dq[k][c] += dp * t_mat[(j, k)];
                }
            }
        }
        let mut q_soil = [0.0; 3];
        let pins = this.front.pins(&q);
        out.tip = pins.tip;
        if let Some(soil) = &this.params.soil {
            let tip = pins.tip;
            let tipd = [0, 1].map(|c| (0..3).map(|k| dtip_dq[k][c] * qd[k]).sum::<f64>());
            let (sa, ca) = soil.incline_rad.sin_cos();
            let n = [-sa, ca];
            let t = [ca, sa];
            let depth = (soil.point_m[0] - tip[0]) * n[0] + (soil.point_m[1] - tip[1]) * n[1];
            let vn = tipd[0] * n[0] + tipd[1] * n[1];
            let vt = tipd[0] * t[0] + tipd[1] * t[1];
            let floor = x[ix::FLOOR];
            let direction = vt / (vt * vt + soil.friction_smoothing_mps.powi(2)).sqrt();
            let mut fx = [0.0; 2];
            if depth > floor {
                let pen = depth - floor;
                let damping = soil.damping_nspm * (pen / (pen + SOIL_DAMPING_ONSET_M));
                let normal = (soil.stiffness_npm * pen - damping * vn).max(0.0);
                let tangential = -soil.friction_coefficient * normal * direction;
                fx = [
                    normal * n[0] + tangential * t[0],
                    normal * n[1] + tangential * t[1],
                ];
            }
            if depth > 0.0 && soil.unit_weight_npm3 > 0.0 {
                // Rake angle of the face from the tip to the bucket pin against the surface
                // behind the cut, measured in the frame (cutting direction, normal).
                let face = [pins.bucket_pin[0] - tip[0], pins.bucket_pin[1] - tip[1]];
                let travel = [t[0] * vt.signum(), t[1] * vt.signum()];
                let beta = (face[0] * n[0] + face[1] * n[1])
                    .atan2(-(face[0] * travel[0] + face[1] * travel[1]));
                let table = crate::soil::CuttingTable::new(
                    soil.friction_angle_rad,
                    soil.friction_coefficient.atan(),
                );
                let (h, v) = table.force(
                    beta,
                    depth,
                    soil.cutting_width_m,
                    soil.unit_weight_npm3,
                    soil.surcharge_pa,
                );
                let cut = [
                    -h * direction * t[0] - v * direction.abs() * n[0],
                    -h * direction * t[1] - v * direction.abs() * n[1],
                ];
                fx = [fx[0] + cut[0], fx[1] + cut[1]];
                out.cutting_force = cut;
            }
            out.contact_force = fx;
            out.penetration = depth.max(0.0);
            let carried = x[ix::CARRY];
            let weight = if carried > 0.0 {
                soil.unit_weight_npm3 * carried
            } else {
                0.0
            };
            for k in 0..3 {
                q_soil[k] = fx[0] * dtip_dq[k][0] + fx[1] * dtip_dq[k][1] - weight * dpay_dq[k][1];
            }
            if soil.unit_weight_npm3 > 0.0 {
                dx[ix::FLOOR] = (depth.max(0.0) - floor) * vt.abs() / soil.cut_length_m;
                // The opening is on the bucket's side away from the bowl (the payload
                // point's side of the tip-pin chord): moving that way fills the bucket.
                let chord = [
                    pins.tip[0] - pins.bucket_pin[0],
                    pins.tip[1] - pins.bucket_pin[1],
                ];
                let bowl_side = [-chord[1], chord[0]];
                let into_opening = -vt * (t[0] * bowl_side[0] + t[1] * bowl_side[1]) > 0.0;
                if into_opening && carried * soil.swell_factor < soil.bucket_capacity_m3 {
                    dx[ix::CARRY] = soil.cutting_width_m * depth.max(0.0) * vt.abs();
                }
            }
        }

        // Stage 6: rigid-body accelerations in joint space (Kane's sums, `T^T M T`), the
        // stuck joints removed from the system and their holding forces from their rows.
        let sc = crate::mechanics::absolute_sin_cos(&sq);
        let d = this
            .front
            .dynamics_kane(&sc, &crate::mechanics::absolute_rates(&qd));
        let mq = t_mat.transpose() * d.mass * t_mat;
        let bias = t_mat.transpose() * (d.velocity_product + d.gravity);
        let rhs = nalgebra::Vector3::from_fn(|k, _| tau_joint[k] + q_soil[k] - bias[k]);
        let free: Vec<usize> = (0..3).filter(|&k| !stuck[k]).collect();
        let mut qdd = [0.0; 3];
        if !free.is_empty() {
            let m =
                nalgebra::DMatrix::from_fn(free.len(), free.len(), |a, b| mq[(free[a], free[b])]);
            let r = nalgebra::DVector::from_fn(free.len(), |a, _| rhs[free[a]]);
            let sol = m.lu().solve(&r).expect("SPD");
            for (a, &k) in free.iter().enumerate() {
                qdd[k] = sol[a];
            }
        }
        let mut release = [0.0; 3];
        for k in 0..3 {
            dx[ix::Q + k] = qd[k];
            dx[ix::QD + k] = qdd[k];
            if stuck[k] {
                // Friction force (opposing extension) that keeps joint k at rest.
                let needed: f64 = (0..3).map(|j| mq[(k, j)] * qdd[j]).sum::<f64>() - rhs[k];
                let f_hold = -needed / jac[k];
                out.friction_force[k] = f_hold;
                if f_hold.abs() > breakaway[k] {
                    release[k] = f_hold.signum();
                }
            }
        }
        out.piston = l;
        out.piston_rate = ld;
        out.cylinder_force = force;
        let _ = DIAG;
        (dx, release)
    }

    // Hydraulic stage: pressure derivatives written to `dx`; returns the net pressure
    // force on each piston (extending positive), N.
    fn hydraulics_reference(
        p: &Plant,
        x: &[f64; N_STATES],
        l: &[f64; 3],
        ld: &[f64; 3],
        dx: &mut [f64; N_STATES],
        out: &mut Outputs,
    ) -> [f64; 3] {
        const DIAG: bool = true;
        let this = p;
        let h = &this.params.hydraulics;
        let c = &this.circuit;
        let prod = h.circuit == crate::params::CircuitVariant::Production;
        let ln = &h.lines;
        let p_pump = [x[ix::PP], x[ix::PP + 1]];
        let mut supply = [0.0f64; 2];
        let mut bypass_inv = [0.0f64; 2];
        let mut bypass_closed = [false; 2];
        let mut land = |pump: usize, abp: f64| {
            if abp <= 0.0 {
                bypass_closed[pump] = true;
            } else {
                bypass_inv[pump] += 1.0 / (abp * abp);
            }
        };
        // Metering shape s^n of a spool at x: the meter-out notch over its full area.
        let shape = |v: &ValveParams, x: f64| {
            let a = metering_areas(v, x);
            a[1] / v.meter_out_area_m2 + a[3] / (v.meter_out_area_m2 * v.extend_meter_out_fraction)
        };
        let mut q_valve = [[0.0f64; 2]; 3];
        for i in 0..3 {
            let v = &h.valves[i];
            let pump = PUMP_OF_LINK[i];
            let pp = p_pump[pump];
            let pa = x[ix::PA + i];
            let pb = x[ix::PB + i];
            let xs = x[ix::X + i];
            let [a_pa, a_at, a_pb, mut a_bt] = metering_areas(v, xs);
            if prod && i == ARM && xs > 0.0 {
                // Arm-in regeneration cut: the restricted rod-to-tank notch opens with the
                // head pressure.
                let r = &h.regeneration;
                let open = ((pa - r.arm_cut_pa) / r.arm_cut_span_pa).clamp(0.0, 1.0);
                let frac = v.extend_meter_out_fraction;
                a_bt *= (frac + (1.0 - frac) * open) / frac;
            }
            // The head line carries main and confluence flow together in the production
            // circuit (boom, arm): each path sees it at half its area.
            let head_line = if prod && i != BUCKET {
                0.5 * ln.head_area_m2[i]
            } else {
                ln.head_area_m2[i]
            };
            let a_pa = series_area(&[a_pa, head_line]);
            let a_pb = series_area(&[a_pb, ln.rod_area_m2[i]]);
            let a_at = series_area(&[a_at, ln.head_area_m2[i], ln.return_area_m2]);
            let a_bt = series_area(&[a_bt, ln.rod_area_m2[i], ln.return_area_m2]);
            let leak = v.leakage_m3pspa;
            // Load-check valve: no back-flow from the cylinder into the pump line.
            let q_pa = c.orifice(a_pa, pp - pa).max(0.0) + leak * (pp - pa);
            let q_pb = c.orifice(a_pb, pp - pb).max(0.0) + leak * (pp - pb);
            let q_at = c.orifice(a_at, pa) + leak * pa;
            let q_bt = c.orifice(a_bt, pb) + leak * pb;
            let relief_a = Circuit::relief(&h.port_relief, pa) - Circuit::relief(&h.makeup, -pa);
            let relief_b = Circuit::relief(&h.port_relief, pb) - Circuit::relief(&h.makeup, -pb);
            q_valve[i] = [q_pa - q_at - relief_a, q_pb - q_bt - relief_b];
            supply[pump] += q_pa + q_pb;
            land(pump, bypass_area(v, xs));
            if DIAG {
                out.valve_supply_flow[i] = q_pa + q_pb;
            }
        }
        if prod {
            let cf = &h.confluence;
            let rg = &h.regeneration;
            let section = |main: &ValveParams, s: &crate::params::ConfluenceSection, scale: f64| {
                ValveParams {
                    meter_in_area_m2: s.meter_in_area_m2 * scale,
                    parallel_feed_area_m2: s.parallel_feed_area_m2,
                    bypass_area_m2: s.bypass_area_m2,
                    bypass_residual: s.bypass_residual,
                    ..*main
                }
            };
            let (xb, xa) = (x[ix::X + BOOM], x[ix::X + ARM]);
            let (pab, pbb, paa, pba) = (
                x[ix::PA + BOOM],
                x[ix::PB + BOOM],
                x[ix::PA + ARM],
                x[ix::PB + ARM],
            );
            // Boom 2 on pump 2, boom up only.
            let b2 = section(&h.valves[BOOM], &cf.boom, 1.0);
            let a = series_area(&[
                metering_areas(&b2, xb.max(0.0))[0],
                0.5 * ln.head_area_m2[BOOM],
            ]);
            let q = c.orifice(a, p_pump[1] - pab).max(0.0);
            q_valve[BOOM][0] += q;
            supply[1] += q;
            out.valve_supply_flow[BOOM] += q;
            land(1, bypass_area(&b2, xb.max(0.0)));
            // Arm 2 on pump 1, arm in only, closed by boom-up pilot (boom priority).
            let boom_up = if xb > 0.0 {
                shape(&h.valves[BOOM], xb)
            } else {
                0.0
            };
            let a2 = section(&h.valves[ARM], &cf.arm, 1.0 - cf.boom_priority * boom_up);
            let a = series_area(&[
                metering_areas(&a2, xa.max(0.0))[0],
                0.5 * ln.head_area_m2[ARM],
            ]);
            let q = c.orifice(a, p_pump[0] - paa).max(0.0);
            q_valve[ARM][0] += q;
            supply[0] += q;
            out.valve_supply_flow[ARM] += q;
            land(
                0,
                bypass_area(&section(&h.valves[ARM], &cf.arm, 1.0), xa.max(0.0)),
            );
            // Regeneration: boom down head to rod, arm in rod to head (check valves).
            if xb < 0.0 {
                let a = series_area(&[
                    rg.boom_area_m2 * shape(&h.valves[BOOM], xb),
                    ln.head_area_m2[BOOM],
                    ln.rod_area_m2[BOOM],
                ]);
                let q = c.orifice(a, pab - pbb).max(0.0);
                q_valve[BOOM][0] -= q;
                q_valve[BOOM][1] += q;
            }
            if xa > 0.0 {
                let a = series_area(&[
                    rg.arm_area_m2 * shape(&h.valves[ARM], xa),
                    ln.head_area_m2[ARM],
                    ln.rod_area_m2[ARM],
                ]);
                let q = c.orifice(a, pba - paa).max(0.0);
                q_valve[ARM][0] += q;
                q_valve[ARM][1] -= q;
            }
        }
        let mut force = [0.0; 3];
        for (i, cyl) in this.params.actuators.cylinders().iter().enumerate() {
            let pa = x[ix::PA + i];
            let pb = x[ix::PB + i];
            let [aa, ab] = this.areas[i];
            let stroke = cyl.stroke_m;
            let lc = l[i].clamp(0.0, stroke);
            let va = cyl.head_dead_volume_m3 + aa * lc;
            let vb = cyl.rod_dead_volume_m3 + ab * (stroke - lc);
            dx[ix::PA + i] = c.pressure_rate(pa, va, q_valve[i][0] - aa * ld[i]);
            dx[ix::PB + i] = c.pressure_rate(pb, vb, q_valve[i][1] + ab * ld[i]);
            force[i] = pa * aa - pb * ab;
        }
        let p_sum = p_pump[0] + p_pump[1];
        for j in 0..2 {
            let pp = p_pump[j];
            let a_bp = if bypass_closed[j] {
                0.0
            } else {
                1.0 / bypass_inv[j].sqrt()
            };
            let (q_bp, p_nc) = c.bypass(a_bp, pp);
            let eps = x[ix::EPS + j];
            let q_pump = eps * h.pump_max_flow_m3ps;
            let q_relief = Circuit::relief(&h.main_relief, pp);
            dx[ix::PP + j] = c.pressure_rate(
                pp,
                h.pump_line_volume_m3,
                q_pump - q_bp - supply[j] - q_relief,
            );
            dx[ix::EPS + j] = (c.pump_target(p_nc, p_sum) - eps) / h.pump_time_constant_s;
            if DIAG {
                out.pump_flow[j] = q_pump;
                out.bypass_flow[j] = q_bp;
                out.relief_flow[j] = q_relief;
                out.negative_control_pressure[j] = p_nc;
            }
        }
        force
    }

    #[test]
    fn derivative_matches_the_reference_transcription() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for (circuit, soil) in [CircuitVariant::Production, CircuitVariant::Paper]
            .into_iter()
            .flat_map(|c| {
                [
                    None,
                    Some(SoilParams::default()),
                    Some(SoilParams {
                        incline_rad: 0.3,
                        point_m: [6.0, -1.0],
                        ..SoilParams::hard()
                    }),
                ]
                .map(|soil| (c, soil))
            })
        {
            let mut params = PlantParams {
                soil,
                ..Default::default()
            };
            params.hydraulics.circuit = circuit;
            let mut plant = Plant::new(params).unwrap();
            let mut worst = [0.0f64; N_STATES];
            for k in 0..4000 {
                // Random commands, stepped, with random perturbations of the states.
                if k % 50 == 0 {
                    let q = [0, 1, 2].map(|i| {
                        let [lo, hi] = plant.linkage().joint_range(i);
                        lo + (hi - lo) * rng.random_range(0.02..0.98)
                    });
                    plant.reset(q).unwrap();
                }
                let u = [0, 1, 2].map(|_| {
                    if rng.random_bool(0.2) {
                        0.0
                    } else {
                        rng.random_range(-1.0..1.0)
                    }
                });
                if plant.step(&u).is_err() {
                    continue;
                }
                let mut x = plant.state().to_vector();
                for (i, v) in x.iter_mut().enumerate() {
                    let scale = if (ix::PA..ix::EPS).contains(&i) {
                        1e6
                    } else {
                        0.05
                    };
                    if rng.random_bool(0.3) {
                        *v += scale * rng.random_range(-1.0..1.0);
                    }
                }
                // Random friction modes; a stuck joint is at rest.
                let modes = [0, 1, 2].map(|_| {
                    [Mode::Stuck, Mode::Extending, Mode::Retracting][rng.random_range(0..3)]
                });
                for i in 0..3 {
                    if modes[i].is_stuck() {
                        x[ix::QD + i] = 0.0;
                    }
                }
                let mut o_ref = Outputs::default();
                let (f_ref, rel_ref) = derivative_reference(&plant, &x, &u, &modes, &mut o_ref);
                let mut o = Outputs::default();
                let (f, holding) =
                    plant.derivative::<true>(&x, &joint_sin_cos(&x), &u, &modes, &mut o);
                let rel_prod = holding.release();
                let force_close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1e4);
                for i in 0..3 {
                    assert!(
                        force_close(o.friction_force[i], o_ref.friction_force[i]),
                        "friction {i}: {o:?} vs {o_ref:?}"
                    );
                    assert!(
                        force_close(o.breakaway_force[i], o_ref.breakaway_force[i]),
                        "breakaway {i}: {o:?} vs {o_ref:?}"
                    );
                    assert!(
                        force_close(o.end_stop_force[i], o_ref.end_stop_force[i]),
                        "stop {i}: {o:?} vs {o_ref:?}"
                    );
                    let margin = (o_ref.friction_force[i].abs() - o_ref.breakaway_force[i]).abs();
                    assert!(
                        rel_prod[i] == rel_ref[i] || margin < 1e-6 * o_ref.breakaway_force[i],
                        "release {i}: {rel_prod:?} vs {rel_ref:?}"
                    );
                }
                for c in 0..2 {
                    assert!(
                        force_close(o.contact_force[c], o_ref.contact_force[c])
                            && force_close(o.cutting_force[c], o_ref.cutting_force[c]),
                        "soil: {o:?} vs {o_ref:?}"
                    );
                }
                for i in 0..N_STATES {
                    // Relative, with a floor of the size of the terms a rate is the
                    // difference of (pressure rates: `beta Q_pump / V` ~ 1e9 Pa/s).
                    // Joint accelerations: relative to the largest of the three (they are
                    // solved together; stuck joints' rows are removed in different ways).
                    let acc_scale = (0..3).map(|k| f_ref[ix::QD + k].abs()).fold(1.0, f64::max);
                    let floor = if (ix::PA..ix::EPS).contains(&i) {
                        1e9
                    } else if (ix::QD..ix::QD + 3).contains(&i) {
                        acc_scale
                    } else {
                        1.0
                    };
                    let err = (f[i] - f_ref[i]).abs() / f_ref[i].abs().max(floor);
                    worst[i] = worst[i].max(err);
                }
                let rel = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs().max(1e-9);
                // A piston displacement is a difference of pin distances of 2-3 m: its
                // rounding is relative to a metre, not to itself near the stroke ends.
                let rel_m = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs().max(1.0);
                for i in 0..3 {
                    assert!(
                        rel_m(o.piston[i], o_ref.piston[i])
                            && rel(o.piston_rate[i], o_ref.piston_rate[i]),
                        "{o:?} vs {o_ref:?}"
                    );
                    assert!(
                        rel(o.valve_supply_flow[i], o_ref.valve_supply_flow[i]),
                        "{o:?} vs {o_ref:?}"
                    );
                }
                for j in 0..2 {
                    assert!(
                        rel(o.bypass_flow[j], o_ref.bypass_flow[j])
                            && rel(
                                o.negative_control_pressure[j],
                                o_ref.negative_control_pressure[j]
                            ),
                        "{o:?} vs {o_ref:?}"
                    );
                }
            }
            eprintln!("worst relative derivative differences: {worst:?}");
            for (i, w) in worst.iter().enumerate() {
                // The joint accelerations come from two different solves (adjugate of the
                // closed-form joint-space matrix with held rows replaced; LU of Kane's
                // `T^T M T` restricted to the free joints): rounding amplified by the
                // matrix's condition number, ~1e-10 on hard ground.
                let bound = if (ix::QD..ix::QD + 3).contains(&i) {
                    1e-9
                } else {
                    1e-11
                };
                assert!(*w < bound, "state {i}: relative difference {w:e}");
            }
        }
    }

    #[test]
    fn step_is_deterministic() {
        let run = || {
            let mut plant = Plant::new(PlantParams::default()).unwrap();
            for k in 0..300 {
                let t = k as f64 * 0.01;
                plant
                    .step(&[(2.0 * t).sin(), (3.0 * t).cos(), 0.8])
                    .unwrap();
            }
            plant.state().to_vector().map(f64::to_bits)
        };
        assert_eq!(run(), run());
    }
}
