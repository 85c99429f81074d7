//! The sensors: resolvers and pressure transducers.

use super::check::{check, Range};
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

/// The range of `angle_noise_rad`, rad.
pub(crate) const ANGLE_NOISE: Range = Range::up_to(
    0.0175,
    "rad",
    "admissible: up to 1 deg, far above a 14-bit resolver's 0.38 mrad step; admission also bounds it against the joint ranges",
);

/// The range of `pressure_noise_pa`, Pa.
pub(crate) const PRESSURE_NOISE: Range = Range::up_to(1e6, "Pa", "admissible: up to 10 bar");

impl SensorParams {
    /// Checks the section; fields are named `sensors.*`.
    pub(crate) fn validate(&self) -> Result<(), ParamError> {
        check(
            "sensors.resolver_bits",
            self.resolver_bits as f64,
            Range::closed(1.0, 24.0, "bits", "admissible: 1-24 bits; 14-bit resolvers"),
        )?;
        check("sensors.angle_noise_rad", self.angle_noise_rad, ANGLE_NOISE)?;
        check(
            "sensors.pressure_noise_pa",
            self.pressure_noise_pa,
            PRESSURE_NOISE,
        )
    }
}
