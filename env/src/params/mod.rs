//! Physical parameters of the plant, grouped in plain serde structs with documented defaults.
//!
//! Every field carries its unit, its default and its source. Sources are the paper
//! (Lee & Chang, Control Engineering Practice 10 (2002)), spec sheets of 20-22 t
//! machines (CAT 320, Komatsu PC200-8, Hyundai R300LC-9S) or an estimate with its reasoning.
//!
//! Frames and conventions (used everywhere in this crate):
//! - Base frame: origin at the boom foot pin, x forward (away from the cab), y up, in the
//!   vertical plane of the front. The machine does not swing or travel.
//! - `q[0]` boom angle: angle of the boom line (boom foot pin to boom-arm pin) above the
//!   horizontal, positive up (counter-clockwise).
//! - `q[1]` arm angle: angle from the extension of the boom line to the arm line (boom-arm
//!   pin to arm-bucket pin), positive clockwise, i.e. positive = arm folded in. 0 = arm in
//!   line with the boom.
//! - `q[2]` bucket angle: angle from the extension of the arm line to the bucket line
//!   (bucket pin to tooth tip), positive clockwise = curl.
//! - Absolute link angles: `phi1 = q0`, `phi2 = q0 - q1`, `phi3 = q0 - q1 - q2`.
//! - Piston displacement `l[i]`: cylinder length minus its fully retracted length, 0..stroke.
//!   A positive command extends its cylinder: boom up, arm in, bucket curl.
//!
//! One file per section (`mechanics`, `cylinders`, `linkage`, `actuators`, `valves`,
//! `circuit`, `lines`, `hydraulics`, `pilot`, `soil`, `sensors`, `switches`,
//! `integrator`; `topology`, the circuit's topology that the plant reads); each section
//! checks its own fields with the one range check of `check.rs`, and
//! [`PlantParams::validate`] runs them in order.

mod actuators;
pub mod check;
mod circuit;
mod constants;
mod cylinders;
mod hydraulics;
mod integrator;
mod lines;
mod linkage;
mod mechanics;
pub mod path;
mod per_link;
mod pilot;
mod sensors;
mod soil;
mod switches;
pub mod topology;
mod valves;

pub use actuators::ActuatorParams;
pub use circuit::{CircuitVariant, ConfluenceParams, ConfluenceSection, RegenerationParams};
pub use constants::{ARM, BOOM, BUCKET, GRAVITY, LINK_NAMES, P_ATM};
pub use cylinders::CylinderParams;
pub use hydraulics::{HydraulicParams, PUMP_OF_LINK};
pub use integrator::IntegratorParams;
pub use lines::{line_loss_area, LineParams};
pub use linkage::LinkageParams;
pub use mechanics::{BaseParams, LinkParams, MechanicsParams};
pub use pilot::PilotParams;
pub use sensors::SensorParams;
pub(crate) use sensors::{ANGLE_NOISE, PRESSURE_NOISE};
pub use soil::{SoilParams, MAX_PROFILE_POINTS, TERRAIN_HEIGHT, TERRAIN_HEIGHT_M};
pub use switches::ModelSwitches;
pub use topology::Topology;
pub use valves::{HoldingValveParams, HoldingValves, ReliefParams, ValveParams};

use crate::error::ParamError;
use serde::{Deserialize, Serialize};

/// All parameters of the plant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct PlantParams {
    /// Rigid-body front.
    pub mechanics: MechanicsParams,
    /// Cylinders and linkage.
    pub actuators: ActuatorParams,
    /// Pumps, valves, reliefs, oil.
    pub hydraulics: HydraulicParams,
    /// EPPR and main spool dynamics.
    pub pilot: PilotParams,
    /// Soil surface; `None` = free space.
    pub soil: Option<SoilParams>,
    /// Sensors.
    pub sensors: SensorParams,
    /// Model switches.
    pub switches: ModelSwitches,
    /// Integration.
    pub integrator: IntegratorParams,
}

impl PlantParams {
    /// Reads parameters from a JSON (`.json`) or TOML (any other extension) file. Missing
    /// fields take their defaults; unknown fields are an error. The result is validated.
    pub fn from_file(path: &std::path::Path) -> Result<Self, ParamError> {
        let path_s = path.display().to_string();
        let params: Self = crate::config_file::read(path).map_err(|e| match e {
            crate::config_file::FileError::Io(message) => ParamError::Io {
                path: path_s.clone(),
                message,
            },
            crate::config_file::FileError::Parse(message) => ParamError::Parse {
                path: path_s.clone(),
                message,
            },
        })?;
        params.validate()?;
        Ok(params)
    }

    /// Checks that every parameter is physical; the error names the first bad field.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.mechanics.validate()?;
        self.actuators.validate()?;
        self.hydraulics.validate()?;
        self.pilot.validate()?;
        if let Some(s) = &self.soil {
            s.validate()?;
        }
        self.sensors.validate()?;
        self.integrator.validate()
    }
}
