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
}

impl Default for PilotParams {
    fn default() -> Self {
        Self {
            max_pilot_pressure_pa: 3.9e6,
            eppr_time_constant_s: 0.045,
            spool_natural_frequency_radps: 2.0 * std::f64::consts::PI * 12.0,
            spool_damping_ratio: 0.9,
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
        )
    }
}
