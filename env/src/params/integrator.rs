//! Integration settings: control period and substeps.

use super::check::{check, End, Range};
use crate::error::ParamError;
use serde::{Deserialize, Serialize};

/// Integration settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IntegratorParams {
    /// Control period (zero-order hold of the command), s. Default 0.01 (the paper's
    /// 100 Hz DSP loop).
    pub control_period_s: f64,
    /// Substeps per control period; 0 = choose from the stiffest time constant
    /// (see [`crate::Plant::substep_ceiling`]). Default 0.
    pub substeps: u32,
}

impl Default for IntegratorParams {
    fn default() -> Self {
        Self {
            control_period_s: 0.01,
            substeps: 0,
        }
    }
}

impl IntegratorParams {
    /// Checks the section; fields are named `integrator.*`.
    pub(crate) fn validate(&self) -> Result<(), ParamError> {
        check(
            "integrator.control_period_s",
            self.control_period_s,
            Range::closed(
                1e-4,
                0.1,
                "s",
                "admissible: 10 kHz to 10 Hz; the paper's 100 Hz",
            ),
        )?;
        check(
            "integrator.substeps",
            self.substeps as f64,
            Range::new(End::Closed(0.0), End::Closed(100_000.0), "1", "admissible: 0 = chosen by the plant; the server admits at most its own substep limit"),
        )
    }
}
