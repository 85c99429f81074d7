//! The model: everything the derivative reads (the parameters, the rigid front, the
//! cylinder linkage, the circuit's element constants and the constants prepared from
//! them), apart from the integrator's state and rule in [`super::Plant`].

use crate::error::ParamError;
use crate::friction::CylinderFriction;
use crate::hydraulics::{Circuit, HoldingShape, Paths, ValveShape};
use crate::linkage::Linkage;
use crate::mechanics::{Base, RigidFront};
use crate::params::topology::LAYOUT;
use crate::params::{CircuitVariant, PlantParams, SoilParams};
use crate::soil::Balovnev;
use crate::terrain::Terrain;

/// The plant's model: parameters and what is built from them once. The derivative
/// stages ([`super::stages`]) are methods of it.
#[derive(Debug, Clone)]
pub(crate) struct Model {
    /// Parameters in use.
    pub(crate) params: PlantParams,
    /// Rigid-body model of boom, arm and bucket.
    pub(crate) front: RigidFront,
    /// The base on its track-ground contact (`None` with `switches.base_pitch` off: the
    /// base is fixed).
    pub(crate) base: Option<Base>,
    /// Cylinder geometry.
    pub(crate) linkage: Linkage,
    /// Element constants of the hydraulic circuit.
    pub(crate) circuit: Circuit,
    /// Head and rod piston areas of each link's cylinder(s), m^2.
    pub(crate) areas: [[f64; 2]; 3],
    /// Constants prepared for the derivative.
    pub(crate) prep: Prepared,
    /// The terrain under the soil surface (None in free space): discrete state, held
    /// through a control step and updated after it ([`super::Plant::step_command`]).
    pub(crate) terrain: Option<Terrain>,
    /// The terrain's starting profile (validated; empty: level), kept for a new soil.
    pub(crate) profile: Vec<[f64; 2]>,
    /// Evaluations of the derivative since the model was built
    /// ([`super::Plant::derivative_evaluations`]).
    pub(crate) evaluations: Counter,
}

/// A count that `&self` methods add to: the derivative is evaluated through `&Model`. A
/// relaxed load and store (not an atomic add: one thread steps a plant at a time), so
/// the count costs two plain moves per evaluation and the model stays `Sync`.
#[derive(Debug, Default)]
pub(crate) struct Counter(std::sync::atomic::AtomicU64);

impl Counter {
    /// Adds one.
    #[inline(always)]
    pub(crate) fn bump(&self) {
        use std::sync::atomic::Ordering::Relaxed;
        self.0.store(self.0.load(Relaxed).wrapping_add(1), Relaxed);
    }

    /// The count.
    pub(crate) fn get(&self) -> u64 {
        self.0.load(std::sync::atomic::Ordering::Relaxed)
    }
}

impl Clone for Counter {
    fn clone(&self) -> Self {
        Self(std::sync::atomic::AtomicU64::new(self.get()))
    }
}

impl Model {
    /// Builds the model of validated parameters.
    pub(crate) fn new(params: PlantParams) -> Result<Self, ParamError> {
        params.validate()?;
        let front = RigidFront::new(&params.mechanics);
        let base = params
            .switches
            .base_pitch
            .then(|| Base::new(&params.mechanics.base));
        let lengths = front.lengths();
        let linkage = Linkage::new(&params.actuators, lengths[0], lengths[1])?;
        let circuit = Circuit::new(&params.hydraulics);
        let areas = params
            .actuators
            .cylinders()
            .map(|c| [c.head_area(), c.rod_area()]);
        let prep = Prepared::new(&params);
        let terrain = params.soil.as_ref().map(|s| Terrain::new(s, &[]));
        Ok(Self {
            params,
            front,
            base,
            linkage,
            circuit,
            areas,
            prep,
            terrain,
            profile: Vec::new(),
            evaluations: Counter::default(),
        })
    }

    /// Replaces the terrain's starting profile (validated here: a bad one is an error
    /// naming the point, and changes nothing) and builds the terrain from it.
    pub(crate) fn set_profile(&mut self, profile: &[[f64; 2]]) -> Result<(), ParamError> {
        crate::terrain::validate_profile(profile)?;
        self.profile = profile.to_vec();
        self.terrain = self
            .params
            .soil
            .as_ref()
            .map(|s| Terrain::new(s, &self.profile));
        Ok(())
    }

    /// Replaces the soil surface (`None` = free space).
    pub(crate) fn set_soil(&mut self, soil: Option<SoilParams>) -> Result<(), ParamError> {
        let mut p = self.params.clone();
        p.soil = soil;
        p.validate()?;
        self.prep = Prepared::new(&p);
        self.terrain = p.soil.as_ref().map(|s| Terrain::new(s, &self.profile));
        self.params = p;
        Ok(())
    }

    /// Depth of the point `tip` below the ground (the soil's surface line raised by the
    /// terrain's face there), m, with the face's height above the line (m) and the
    /// along-surface coordinate of `tip` (m).
    #[inline(always)]
    pub(crate) fn ground_depth(&self, soil: &SoilParams, tip: [f64; 2]) -> (f64, f64, f64) {
        let (sa, ca) = self.prep.soil_frame;
        let (dx, dy) = (tip[0] - soil.point_m[0], tip[1] - soil.point_m[1]);
        let along = ca * dx + sa * dy;
        let below_line = -(-sa * dx + ca * dy);
        let h = self.terrain.as_ref().map_or(0.0, |t| t.face_at(along));
        (below_line + h, h, along)
    }
}

/// Constants of the derivative prepared from the parameters: reciprocals of its constant
/// divisors, the soil frame.
#[derive(Debug, Clone)]
pub(crate) struct Prepared {
    /// `1 / tau_eppr`, 1/s.
    pub(crate) inv_eppr_tau: f64,
    /// `w^2` of the main spool, 1/s^2.
    pub(crate) spool_w2: f64,
    /// `2 zeta w` of the main spool, 1/s.
    pub(crate) spool_2zw: f64,
    /// Half-width of the EPPR's hysteresis loop, fraction of the maximum pilot pressure.
    pub(crate) eppr_half: f64,
    /// Half-width of the main spools' hysteresis loop, fraction of the stroke.
    pub(crate) spool_half: f64,
    /// The holding valves: boom (head side), arm (rod side).
    pub(crate) holding: [HoldingShape; 2],
    /// Valve geometry.
    pub(crate) valves: [ValveShape; 3],
    /// Flow paths of the circuit.
    pub(crate) paths: Paths,
    /// `1 / tau_pump`, 1/s.
    pub(crate) inv_pump_tau: f64,
    /// Friction constants of each cylinder.
    pub(crate) friction: [CylinderFriction; 3],
    /// Bucket-soil resistance of the soil (None in free space or without unit weight).
    pub(crate) cutting: Option<Balovnev>,
    /// `1 / fill_length` of the soil, 1/m (0 without soil).
    pub(crate) inv_fill_length: f64,
    /// The largest pile ahead of the edge, m^3 in place: a triangle of the opening's
    /// height at the angle of repose over the cutting width, over the swell.
    pub(crate) pile_max_m3: f64,
    /// Sine and cosine of the soil incline (0, 1 without soil).
    pub(crate) soil_frame: (f64, f64),
    /// `1 / cut_length` of the soil, 1/m (0 without soil).
    pub(crate) inv_cut_length: f64,
    /// `tan(clearance_angle)` of the soil, 1 (0 without soil).
    pub(crate) clearance_slope: f64,
}

impl Prepared {
    /// Prepares the constants of the parameters `p`.
    pub(crate) fn new(p: &PlantParams) -> Self {
        let pil = &p.pilot;
        let w = pil.spool_natural_frequency_radps;
        let h = &p.hydraulics;
        let paths = Paths::new(h);
        let topology = h.circuit.topology();
        // The paper's simplified circuit (its Fig. 18) has neither holding valves nor
        // hysteresis; the production circuit has each unless it is switched off.
        let production = h.circuit == CircuitVariant::Production;
        // Each holding valve slot of the layout, fitted where the circuit has it: its
        // chamber's meter-out path (the boom's head side meters out when retracting, the
        // arm's rod side when extending: `Paths::meter_out`'s `[retract, extend]`) and the
        // regeneration passage out of that chamber.
        let holding = [0, 1].map(|k| {
            let slot = LAYOUT.holding_at(k);
            let (i, dir) = (slot.link, slot.chamber.meter_out_dir());
            let v = h.holding.slot(k);
            HoldingShape::new(
                &crate::params::HoldingValveParams {
                    enabled: v.enabled && topology.holding[k].is_some(),
                    ..*v
                },
                pil.max_pilot_pressure_pa,
                paths.meter_out[i][dir],
                LAYOUT
                    .regeneration_on(i, dir)
                    .map_or(f64::INFINITY, |r| paths.regeneration[r]),
                h.valves[i].leakage_m3pspa,
            )
        });
        Self {
            inv_eppr_tau: 1.0 / pil.eppr_time_constant_s,
            spool_w2: w * w,
            spool_2zw: 2.0 * pil.spool_damping_ratio * w,
            eppr_half: if production {
                0.5 * pil.eppr_hysteresis
            } else {
                0.0
            },
            spool_half: if production {
                0.5 * pil.spool_hysteresis
            } else {
                0.0
            },
            holding,
            valves: p.hydraulics.valves.each_ref().map(ValveShape::new),
            paths,
            inv_pump_tau: 1.0 / p.hydraulics.pump_time_constant_s,
            friction: [0, 1, 2].map(|i| CylinderFriction::new(&p.actuators, i)),
            cutting: p
                .soil
                .as_ref()
                .filter(|s| s.unit_weight_npm3 > 0.0)
                .map(|s| Balovnev::of(s, p.mechanics.gravity_mps2)),
            inv_fill_length: p.soil.as_ref().map_or(0.0, |s| 1.0 / s.fill_length_m),
            pile_max_m3: p.soil.as_ref().map_or(0.0, |s| {
                s.cutting_width_m * s.opening_height_m.powi(2)
                    / (2.0 * s.repose_angle_rad.tan() * s.swell_factor)
            }),
            soil_frame: p
                .soil
                .as_ref()
                .map_or((0.0, 1.0), |s| s.incline_rad.sin_cos()),
            inv_cut_length: p.soil.as_ref().map_or(0.0, |s| 1.0 / s.cut_length_m),
            clearance_slope: p.soil.as_ref().map_or(0.0, |s| s.clearance_angle_rad.tan()),
        }
    }
}
