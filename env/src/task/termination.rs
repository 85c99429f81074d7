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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limits_against_hand_values() {
        // Defaults: 1 m from the reference, 0.3 m below the line.
        let lim = Limits::default();
        let r = [5.0, -1.0];
        assert_eq!(termination(&lim, r, r, 0.0), None);
        // 0.6 m and 0.8 m off: 1.0 m (to rounding), at the limit, is still inside.
        assert_eq!(termination(&lim, [5.6, -0.2], r, 0.0), None);
        // 0.9 m and 0.9 m off: sqrt(1.62) = 1.273 m.
        assert_eq!(
            termination(&lim, [5.9, -0.1], r, 0.0).as_deref(),
            Some("tip 1.273 m from its reference (limit 1 m)")
        );
        // 0.25 m below the line is scraping; 0.35 m is digging.
        assert_eq!(termination(&lim, r, r, -0.25), None);
        assert_eq!(
            termination(&lim, r, r, -0.35).as_deref(),
            Some("tip 0.350 m below the task line (limit 0.3 m)")
        );
        // High above the line is no failure of its own.
        assert_eq!(termination(&lim, r, r, 0.9), None);
        // Both at once: the tracking limit is reported.
        assert!(termination(&lim, [7.0, -1.0], r, -0.5)
            .unwrap()
            .starts_with("tip 2.000 m from its reference"));
    }
}
