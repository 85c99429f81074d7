//! Switches for parts of the model.

use serde::{Deserialize, Serialize};

/// Switches for parts of the model (for tests that isolate physics).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelSwitches {
    /// Cylinder forces from chamber pressures. Off: the front is a passive triple pendulum.
    pub hydraulics: bool,
    /// Cylinder seal friction.
    pub friction: bool,
    /// End-of-stroke stops.
    pub end_stops: bool,
}

impl Default for ModelSwitches {
    fn default() -> Self {
        Self {
            hydraulics: true,
            friction: true,
            end_stops: true,
        }
    }
}
