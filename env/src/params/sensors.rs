//! The sensors: resolvers and pressure transducers.

use super::check::{check, End, Range};
use crate::error::ParamError;
use serde::{Deserialize, Serialize};

/// Sensors: resolvers on the joints, pressure transducers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorParams {
    /// Resolver-to-digital converter resolution, bits per revolution. Default 14
    /// (0.022 deg; 12-16 bit converters were usual in 2002).
    pub resolver_bits: u32,
    /// Standard deviation of Gaussian joint-angle noise, rad. Default 0 (off).
    pub angle_noise_rad: f64,
    /// Standard deviation of Gaussian pressure noise, Pa. Default 0 (off).
    pub pressure_noise_pa: f64,
}

impl Default for SensorParams {
    fn default() -> Self {
        Self {
            resolver_bits: 14,
            angle_noise_rad: 0.0,
            pressure_noise_pa: 0.0,
        }
    }
}

impl SensorParams {
    /// Checks the section; fields are named `sensors.*`.
    pub(crate) fn validate(&self) -> Result<(), ParamError> {
        check(
            "sensors.resolver_bits",
            self.resolver_bits as f64,
            Range::new(End::Closed(1.0), End::Closed(24.0), "must be 1..=24"),
        )?;
        check(
            "sensors.angle_noise_rad",
            self.angle_noise_rad,
            Range::NON_NEGATIVE,
        )?;
        check(
            "sensors.pressure_noise_pa",
            self.pressure_noise_pa,
            Range::NON_NEGATIVE,
        )
    }
}
