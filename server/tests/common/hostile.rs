//! The hostile scenarios, shared by the in-process handler tests
//! (`server/tests/hardening.rs`) and the tests over zenoh (the root package's
//! `tests/serve.rs`, through `#[path]`): each must be refused with the listed kind, quickly,
//! before anything is allocated for it.

use excavator_protocol::ErrorKind;

/// `(what, scenario JSON, expected error kind)` for each hostile scenario.
pub fn hostile_scenarios() -> Vec<(&'static str, String, ErrorKind)> {
    vec![
        (
            "1 ns control period",
            r#"{"plant": {"integrator": {"control_period_s": 1e-9}}}"#.into(),
            ErrorKind::InvalidScenario,
        ),
        (
            "10,000 s control period",
            r#"{"plant": {"integrator": {"control_period_s": 1e4}}}"#.into(),
            ErrorKind::InvalidScenario,
        ),
        (
            "bulk modulus 1e15",
            r#"{"plant": {"hydraulics": {"bulk_modulus_pa": 1e15}}}"#.into(),
            ErrorKind::LimitExceeded,
        ),
        (
            "4 MB name",
            format!(r#"{{"name": "{}"}}"#, "x".repeat(4 << 20)),
            ErrorKind::LimitExceeded,
        ),
        (
            "200-byte name",
            format!(r#"{{"name": "{}"}}"#, "x".repeat(200)),
            ErrorKind::LimitExceeded,
        ),
        (
            "hour-long line",
            r#"{"line": {"duration_s": 3600, "ramp_s": 10}}"#.into(),
            ErrorKind::LimitExceeded,
        ),
        (
            "31 s episode",
            r#"{"line": {"duration_s": 29}, "settle_s": 2}"#.into(),
            ErrorKind::LimitExceeded,
        ),
        (
            "100,000 explicit substeps",
            r#"{"plant": {"integrator": {"substeps": 100000}}}"#.into(),
            ErrorKind::LimitExceeded,
        ),
    ]
}
