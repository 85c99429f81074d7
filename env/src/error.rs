//! Typed errors of the plant.

use thiserror::Error;

/// A parameter set that cannot be used.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ParamError {
    /// A field has a value that is not physical.
    #[error("invalid parameter `{field}` = {value}: {reason}")]
    NonPhysical {
        /// Dotted path of the field, e.g. `mechanics.boom.mass_kg`.
        field: String,
        /// The offending value.
        value: f64,
        /// What the value must satisfy.
        reason: &'static str,
    },
    /// The file could not be read.
    #[error("cannot read parameter file {path}: {message}")]
    Io {
        /// File path.
        path: String,
        /// OS error text.
        message: String,
    },
    /// The file is not valid JSON/TOML for the parameter schema (the message names the
    /// field and line).
    #[error("malformed parameter file {path}: {message}")]
    Parse {
        /// File path.
        path: String,
        /// Parser message, naming the field.
        message: String,
    },
    /// A posture outside the joint ranges reachable by the cylinder strokes.
    #[error("posture {link} angle {value_deg:.3} deg is outside its stroke range [{min_deg:.3}, {max_deg:.3}] deg")]
    Posture {
        /// Link name.
        link: &'static str,
        /// Requested angle, deg.
        value_deg: f64,
        /// Lowest angle reachable, deg.
        min_deg: f64,
        /// Highest angle reachable, deg.
        max_deg: f64,
    },
}

/// A command that cannot be applied. The plant state is unchanged.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum CommandError {
    /// NaN or infinity.
    #[error("command for {link} is not finite ({value})")]
    NonFinite {
        /// Link name.
        link: &'static str,
        /// The value.
        value: f64,
    },
    /// Outside [-1, 1].
    #[error("command for {link} is {value}, outside [-1, 1]")]
    OutOfRange {
        /// Link name.
        link: &'static str,
        /// The value.
        value: f64,
    },
}

/// Why a step failed. The plant state is left as it was before the step.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum StepError {
    /// The command was rejected.
    #[error(transparent)]
    Command(#[from] CommandError),
    /// The integration produced a non-finite or non-physical state.
    #[error("plant diverged at t = {time_s:.4} s: {what}")]
    Diverged {
        /// Simulation time at the start of the failed step, s.
        time_s: f64,
        /// Which state left its bounds.
        what: String,
    },
}
