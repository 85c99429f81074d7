//! Mounting geometry of the three cylinders.

use super::check::{check, Range};
use crate::error::ParamError;
use serde::{Deserialize, Serialize};

/// Mounting geometry of the three cylinders (points in the frames named per field).
///
/// Chosen (estimated) so that the strokes of the CAT 320 cylinders give joint ranges of
/// about boom -31..+52 deg, arm 19..157 deg, bucket -37..+142 deg with moment arms of
/// 0.7-0.95 m (boom), 0.3-0.7 m (arm) and 0.16-0.43 m (bucket), typical of 21 t fronts.
/// The design was a search for monotonic cylinder length over these ranges with nearly
/// constant moment arm; see `tests/geometry.rs`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkageParams {
    /// Boom cylinder base pin in the base frame, m. Default (0.28, -0.90) (estimated).
    pub boom_cyl_base_m: [f64; 2],
    /// Boom cylinder rod pin in the boom frame, m. Default (2.54, -0.41) (estimated).
    pub boom_cyl_rod_m: [f64; 2],
    /// Arm cylinder base pin in the boom frame, m. Default (2.77, 0.96) (estimated).
    pub arm_cyl_base_m: [f64; 2],
    /// Arm cylinder rod pin on the arm's rear lever, in the arm frame, m. Default
    /// (-0.77, 0.22) (estimated).
    pub arm_cyl_rod_m: [f64; 2],
    /// Bucket cylinder base pin in the arm frame, m. Default (0.02, 0.34) (estimated).
    pub bucket_cyl_base_m: [f64; 2],
    /// Pivot of the side link (arm end of the four-bar) in the arm frame, m. Default
    /// (2.52, 0.04) (estimated).
    pub side_link_pivot_m: [f64; 2],
    /// Pin of the H-link on the bucket, in the bucket frame, m. Default (-0.16, 0.29)
    /// (estimated).
    pub h_link_pin_m: [f64; 2],
    /// Side link length (pivot to cylinder rod pin), m. Default 0.64 (estimated).
    pub side_link_length_m: f64,
    /// H-link length (bucket pin to cylinder rod pin), m. Default 0.72 (estimated).
    pub h_link_length_m: f64,
}

impl Default for LinkageParams {
    fn default() -> Self {
        Self {
            boom_cyl_base_m: [0.28, -0.90],
            boom_cyl_rod_m: [2.54, -0.41],
            arm_cyl_base_m: [2.77, 0.96],
            arm_cyl_rod_m: [-0.77, 0.22],
            bucket_cyl_base_m: [0.02, 0.34],
            side_link_pivot_m: [2.52, 0.04],
            h_link_pin_m: [-0.16, 0.29],
            side_link_length_m: 0.64,
            h_link_length_m: 0.72,
        }
    }
}

impl LinkageParams {
    /// Checks the section; fields are named `actuators.linkage.*`.
    pub(crate) fn validate(&self) -> Result<(), ParamError> {
        for (field, p) in [
            ("boom_cyl_base_m", self.boom_cyl_base_m),
            ("boom_cyl_rod_m", self.boom_cyl_rod_m),
            ("arm_cyl_base_m", self.arm_cyl_base_m),
            ("arm_cyl_rod_m", self.arm_cyl_rod_m),
            ("bucket_cyl_base_m", self.bucket_cyl_base_m),
            ("side_link_pivot_m", self.side_link_pivot_m),
            ("h_link_pin_m", self.h_link_pin_m),
        ] {
            for (k, v) in p.iter().enumerate() {
                check(
                    &format!("actuators.linkage.{field}[{k}]"),
                    *v,
                    Range::closed(
                        -20.0,
                        20.0,
                        "m",
                        "admissible: within the longest admissible link",
                    ),
                )?;
            }
        }
        check(
            "actuators.linkage.side_link_length_m",
            self.side_link_length_m,
            Range::closed(
                0.05,
                5.0,
                "m",
                "admissible: 5 cm to 5 m; the class has 0.6-0.7 m",
            ),
        )?;
        check(
            "actuators.linkage.h_link_length_m",
            self.h_link_length_m,
            Range::closed(
                0.05,
                5.0,
                "m",
                "admissible: 5 cm to 5 m; the class has 0.6-0.7 m",
            ),
        )
    }
}
