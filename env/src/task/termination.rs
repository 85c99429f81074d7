//! When an episode fails: the tip too far from its reference or too deep below the task
//! line ([`super::scenario::Limits`]). A plant error ends it too (the episode reports it).

use super::scenario::Limits;

/// Why the step ends the episode, if it does: the true tip `tip` farther than
/// `max_tracking_error_m` from its reference `reference_tip`, or `vertical` (its distance
/// above the task line, m) below `-max_dig_depth_m`. The tracking limit is checked first.
pub(super) fn termination(
    lim: &Limits,
    tip: [f64; 2],
    reference_tip: [f64; 2],
    vertical: f64,
) -> Option<String> {
    let dist = ((tip[0] - reference_tip[0]).powi(2) + (tip[1] - reference_tip[1]).powi(2)).sqrt();
    if dist > lim.max_tracking_error_m {
        return Some(format!(
            "tip {dist:.3} m from its reference (limit {} m)",
            lim.max_tracking_error_m
        ));
    }
    if vertical < -lim.max_dig_depth_m {
        return Some(format!(
            "tip {:.3} m below the task line (limit {} m)",
            -vertical, lim.max_dig_depth_m
        ));
    }
    None
}
