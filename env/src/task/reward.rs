//! The reward of a step: one minus weighted, bounded costs of the true vertical error, the
//! joint errors and the command rate ([`super::scenario::RewardWeights`]).

use super::scenario::RewardWeights;

/// The weighted costs `[vertical, joint, command rate]` of a step, each
/// `weight * g(error / scale)` with `g(x) = x^2 / (1 + x^2)`: `vertical` is the true tip
/// distance above the task line (m), `joint_err` the reference minus the true joint
/// angles (rad), `u` the step's command and `prev_u` the one before.
pub(super) fn reward_terms(
    w: &RewardWeights,
    vertical: f64,
    joint_err: &[f64; 3],
    u: &[f64; 3],
    prev_u: &[f64; 3],
) -> [f64; 3] {
    let g = |x: f64| {
        let x2 = x * x;
        x2 / (1.0 + x2)
    };
    let js = w.joint_scale_deg.to_radians();
    let du = (0..3)
        .map(|i| (u[i] - prev_u[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    [
        w.vertical_weight * g(vertical / w.vertical_scale_m),
        w.joint_weight * joint_err.iter().map(|e| g(e / js)).sum::<f64>() / 3.0,
        w.command_rate_weight * g(du / w.command_rate_scale),
    ]
}

/// The reward of a step from its costs: `1 - sum`, in [0, 1] when the weights sum to at
/// most 1.
pub(super) fn reward(terms: &[f64; 3]) -> f64 {
    1.0 - terms.iter().sum::<f64>()
}
