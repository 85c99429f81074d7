//! The pilot stage: EPPR valves and the spring-centred main spools.

use super::check::{check, Range};
use crate::error::ParamError;
use serde::{Deserialize, Serialize};

/// Pilot stage: EPPR valve and the spring-centred main spool.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PilotParams {
    /// Maximum (saturated) pilot pressure of the EPPR valves, Pa. Default 3.9 MPa (typical
    /// 35-40 bar pilot supply).
    pub max_pilot_pressure_pa: f64,
    /// EPPR first-order time constant, s. Default 0.045 (estimated: 20-50 ms for
    /// proportional pressure reducing valves driving a pilot line).
    pub eppr_time_constant_s: f64,
    /// Natural frequency of the main spool on its centring springs, rad/s. Default
    /// 2 pi 12 Hz (estimated; pilot-operated spools of this size respond in 30-60 ms).
    pub spool_natural_frequency_radps: f64,
    /// Damping ratio of the main spool (pilot line orifices), 1. Default 0.9 (estimated).
    pub spool_damping_ratio: f64,
    /// Width of the EPPR's hysteresis loop (pilot pressure against command, the same
    /// command approached from below and from above), as a fraction of the maximum pilot
    /// pressure, 1. Default [`Self::CLASS_EPPR_HYSTERESIS`], 0.03 (the class's value; 0
    /// switches it off). The loop closes at zero
    /// command (the valve vents) and at full command (it passes the pilot supply).
    /// Production circuit only: the paper's simplified model (`hydraulics.circuit =
    /// "paper"`) has no hysteresis whatever this says.
    pub eppr_hysteresis: f64,
    /// Width of the main spool's hysteresis loop (spool position against pilot pressure:
    /// spool friction against the centring springs), as a fraction of the one-sided
    /// stroke, 1. Default [`Self::CLASS_SPOOL_HYSTERESIS`], 0.02 (the class's value; 0
    /// switches it off). The loop closes at neutral (the preloaded centring
    /// springs recentre the spool) and at full stroke (the stop). Production circuit
    /// only, as `eppr_hysteresis`.
    pub spool_hysteresis: f64,
}

impl PilotParams {
    /// The class's EPPR hysteresis loop width, 1: 0.03 of the maximum pilot pressure
    /// (proportional pressure-reducing cartridges of the kind are rated at about 3 %
    /// hysteresis with PWM dither, e.g. the TS98-31 type's data; estimated for the
    /// class's EPPRs).
    pub const CLASS_EPPR_HYSTERESIS: f64 = 0.03;
    /// The class's main-spool hysteresis loop width, 1: 0.02 of the stroke (estimated:
    /// no figure is published for the class's spools; a spool friction of ~20-30 N
    /// against the ~2.3 kN that the full 3.9 MPa pilot puts on a ~6 cm^2 spool end is a
    /// loop of 2 F / F_full = 2-3 %).
    pub const CLASS_SPOOL_HYSTERESIS: f64 = 0.02;
}

impl Default for PilotParams {
    fn default() -> Self {
        Self {
            max_pilot_pressure_pa: 3.9e6,
            eppr_time_constant_s: 0.045,
            spool_natural_frequency_radps: 2.0 * std::f64::consts::PI * 12.0,
            spool_damping_ratio: 0.9,
            eppr_hysteresis: Self::CLASS_EPPR_HYSTERESIS,
            spool_hysteresis: Self::CLASS_SPOOL_HYSTERESIS,
        }
    }
}

impl PilotParams {
    /// Checks the section; fields are named `pilot.*`.
    pub(crate) fn validate(&self) -> Result<(), ParamError> {
        check(
            "pilot.max_pilot_pressure_pa",
            self.max_pilot_pressure_pa,
            Range::closed(
                1e5,
                1e7,
                "Pa",
                "admissible: 1-100 bar; the class's pilot pump 3.9 MPa",
            ),
        )?;
        check(
            "pilot.eppr_time_constant_s",
            self.eppr_time_constant_s,
            Range::closed(1e-4, 1.0, "s", "admissible: 0.1 ms to 1 s; 45 ms estimated"),
        )?;
        check(
            "pilot.spool_natural_frequency_radps", self.spool_natural_frequency_radps, Range::closed(1.0, 1e4, "rad/s", "admissible: 1 rad/s to 10 krad/s; admission's substep ceiling bounds the stiff end"))?;
        check(
            "pilot.spool_damping_ratio",
            self.spool_damping_ratio,
            Range::closed(0.01, 10.0, "1", "admissible: 0.01-10; 0.9 estimated"),
        )?;
        check(
            "pilot.eppr_hysteresis",
            self.eppr_hysteresis,
            Range::up_to(
                0.2,
                "1",
                "admissible: up to 20 % of the pilot pressure; the class 3 % (off by default)",
            ),
        )?;
        check(
            "pilot.spool_hysteresis",
            self.spool_hysteresis,
            Range::up_to(
                0.2,
                "1",
                "admissible: up to 20 % of the stroke; the class 2 % estimated (off by default)",
            ),
        )
    }
}
