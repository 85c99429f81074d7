//! A scenario's `"preset"` may itself be a scenario object: fields layered over a scenario
//! (what the Python client sends for `reset(options=...)` over a scenario dict), merged by
//! the server alone.

use excavator_env::task::Scenario;
use excavator_server::parse_scenario;

#[test]
fn fields_over_a_nested_scenario_equal_the_scenario_written_whole() {
    let layered = parse_scenario(
        r#"{"preset": {"preset": "gravel-0", "name": "g10", "line": {"incline_deg": 10}}, "payload_kg": 300, "line": {"length_m": 3}}"#,
    )
    .unwrap();
    let whole = parse_scenario(
        r#"{"preset": "gravel-0", "name": "g10", "payload_kg": 300, "line": {"incline_deg": 10, "length_m": 3}}"#,
    )
    .unwrap();
    assert_eq!(layered, whole);
    let mut want = Scenario::preset("gravel-0").unwrap();
    want.name = "g10".into();
    want.payload_kg = 300.0;
    want.line.incline_deg = 10.0;
    want.line.length_m = 3.0;
    assert_eq!(layered, want);
    // The inner scenario's errors are the outer's.
    assert!(parse_scenario(r#"{"preset": {"preset": "nope"}}"#).is_err());
    assert!(parse_scenario(r#"{"preset": [1]}"#).is_err());
}
