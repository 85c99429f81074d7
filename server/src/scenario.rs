//! Scenario text of a request (`scenario_json`): read by excavator-env's
//! [`Scenario::from_text`], the same reading `excavator eval --scenario FILE` uses
//! ([`Scenario::from_file`]), so one scenario is accepted alike by both.

use crate::reply::error_reply;
use excavator_env::task::Scenario;
use excavator_protocol::{ErrorKind, ErrorReply};

/// Parses `scenario_json`: empty = default, a preset name, or a JSON object of `Scenario`
/// fields merged over the default scenario or over the preset named by its `"preset"` key
/// (see [`Scenario::from_document`]). Any failure is an [`ErrorKind::InvalidScenario`].
pub fn parse_scenario(text: &str) -> Result<Scenario, ErrorReply> {
    Scenario::from_text(text).map_err(|e| error_reply(ErrorKind::InvalidScenario, e.to_string()))
}
