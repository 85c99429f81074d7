//! The rigid-body front: links, payload and gravity.

use super::check::{check, End, Range};
use super::constants::{GRAVITY, LINK_NAMES};
use crate::error::ParamError;
use serde::{Deserialize, Serialize};

/// One rigid link of the front.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkParams {
    /// Pin-to-pin length (for the bucket: pin to tooth tip), m.
    pub length_m: f64,
    /// Mass including pins, cylinders attached to the link and linkage, kg.
    pub mass_kg: f64,
    /// Centre of mass in the link frame (x along the link line, y to its left), m.
    pub com_m: [f64; 2],
    /// Moment of inertia about the centre of mass, kg m^2.
    pub inertia_kgm2: f64,
}

/// Mechanics of the planar front (boom, arm, bucket on a fixed base).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MechanicsParams {
    /// Boom. Length 5.68 m (a common 21 t front; with arm and bucket it sums to the paper's
    /// 10.06 m). Mass 1,335 kg: the paper's 2.67 t front split 50/27/23 % like typical
    /// boom/arm/bucket weights of 21 t machines (estimated). CoM 46 % along the line and
    /// 0.30 m above it, because the boom is bent upwards (estimated). Inertia
    /// m (L^2 + h^2) / 12 with section height h = 0.6 m (slender box beam, estimated).
    pub boom: LinkParams,
    /// Arm. Length 2.92 m (common 21 t front). Mass 720 kg (27 % of 2.67 t). CoM at 1.1 m,
    /// nearer the boom pin because of the cylinder bosses and the rear lever (estimated).
    /// Inertia m (L^2 + 0.4^2) / 12 (estimated).
    pub arm: LinkParams,
    /// Bucket, pin to tooth tip. Length 1.46 m (10.06 - 5.68 - 2.92). Mass 615 kg (23 % of
    /// 2.67 t; a 0.92 m^3 bucket of the Robex 210LC-7 weighs 600-700 kg). CoM 0.70 m along,
    /// 0.30 m to the side of the bowl (estimated). Inertia m (L^2 + 0.8^2) / 12 (estimated).
    pub bucket: LinkParams,
    /// Payload carried in the bucket, kg. Default 0. Randomised by the payload range.
    pub payload_kg: f64,
    /// Payload centre of mass in the bucket frame, m. Default (0.8, 0.35): inside the bowl
    /// (estimated from the bucket shape).
    pub payload_com_m: [f64; 2],
    /// Gravitational acceleration, m/s^2. Default standard gravity.
    pub gravity_mps2: f64,
}

impl Default for MechanicsParams {
    fn default() -> Self {
        let rod_i = |m: f64, l: f64, h: f64| m * (l * l + h * h) / 12.0;
        Self {
            boom: LinkParams {
                length_m: 5.68,
                mass_kg: 1335.0,
                com_m: [2.61, 0.30],
                inertia_kgm2: rod_i(1335.0, 5.68, 0.6),
            },
            arm: LinkParams {
                length_m: 2.92,
                mass_kg: 720.0,
                com_m: [1.10, 0.10],
                inertia_kgm2: rod_i(720.0, 2.92, 0.4),
            },
            bucket: LinkParams {
                length_m: 1.46,
                mass_kg: 615.0,
                com_m: [0.70, 0.30],
                inertia_kgm2: rod_i(615.0, 1.46, 0.8),
            },
            payload_kg: 0.0,
            payload_com_m: [0.8, 0.35],
            gravity_mps2: GRAVITY,
        }
    }
}

impl MechanicsParams {
    /// The three links in array order.
    pub fn links(&self) -> [&LinkParams; 3] {
        [&self.boom, &self.arm, &self.bucket]
    }
}

impl MechanicsParams {
    /// Checks the section; fields are named `mechanics.*`.
    pub(crate) fn validate(&self) -> Result<(), ParamError> {
        for (name, link) in LINK_NAMES.iter().zip(self.links()) {
            let f = |s: &str| format!("mechanics.{name}.{s}");
            check(&f("length_m"), link.length_m, LENGTH)?;
            check(&f("mass_kg"), link.mass_kg, MASS)?;
            check(&f("inertia_kgm2"), link.inertia_kgm2, INERTIA)?;
            check(&f("com_m[0]"), link.com_m[0], COM)?;
            check(&f("com_m[1]"), link.com_m[1], COM)?;
        }
        check("mechanics.payload_kg", self.payload_kg, PAYLOAD)?;
        check("mechanics.payload_com_m[0]", self.payload_com_m[0], COM)?;
        check("mechanics.payload_com_m[1]", self.payload_com_m[1], COM)?;
        check("mechanics.gravity_mps2", self.gravity_mps2, GRAVITY_RANGE)
    }
}

/// Link length: 0.1-20 m (admissible: a 21 t front's links are 1.5-6 m; from a tenth of a
/// metre to a 20 m long-reach boom).
const LENGTH: Range = Range::closed(
    0.1,
    20.0,
    "m",
    "admissible: 0.1 to 20 m, around a 21 t front's 1.5-6 m links",
);
/// Link mass: (0, 20,000] kg.
const MASS: Range = Range::new(
    End::Closed(1.0),
    End::Closed(2e4),
    "kg",
    "admissible: 1 kg to 20 t, around the 21 t class's 600-1,400 kg links",
);
/// Link inertia about its centre of mass: (0, 1e6] kg m^2.
const INERTIA: Range = Range::new(
    End::Closed(1e-3),
    End::Closed(1e6),
    "kg m^2",
    "admissible: 20 t on a 20 m link, m L^2 / 12 < 1e6",
);
/// A centre of mass in its link's frame: within 20 m.
const COM: Range = Range::closed(
    -20.0,
    20.0,
    "m",
    "admissible: within the longest admissible link",
);
/// Payload in the bucket: [0, 10,000] kg.
const PAYLOAD: Range = Range::up_to(
    5000.0,
    "kg",
    "admissible: a 0.92 m^3 bucket of 2 t/m^3 soil holds about 1.9 t; 5 t bounds it with room",
);
/// Gravity: [0, 100] m/s^2.
const GRAVITY_RANGE: Range = Range::up_to(
    100.0,
    "m/s^2",
    "admissible: from none to about 10 g; standard gravity 9.80665",
);
