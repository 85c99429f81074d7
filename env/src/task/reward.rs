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

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) {
        assert!((a - b).abs() < 1e-12, "{a} vs {b}");
    }

    #[test]
    fn costs_against_hand_values_with_the_default_weights() {
        // g(x) = x^2 / (1 + x^2); weights 0.8 / 0.1 / 0.1, scales 2 cm, 2 deg, 0.1.
        let w = RewardWeights::default();
        let zero = [0.0; 3];
        // Nothing wrong: no cost, reward 1.
        let t = reward_terms(&w, 0.0, &zero, &zero, &zero);
        assert_eq!(t, [0.0; 3]);
        assert_eq!(reward(&t), 1.0);
        // A 2 cm vertical error costs half its weight: 0.8 g(1) = 0.4; 4 cm (the paper's
        // band) 0.8 g(2) = 0.8 x 4/5 = 0.64. Above or below the line alike.
        close(reward_terms(&w, 0.02, &zero, &zero, &zero)[0], 0.4);
        close(reward_terms(&w, -0.04, &zero, &zero, &zero)[0], 0.64);
        // A 2 deg error of one joint: 0.1 x g(1) / 3 = 0.0166667 (mean over three joints).
        let j = [2f64.to_radians(), 0.0, 0.0];
        close(reward_terms(&w, 0.0, &j, &zero, &zero)[1], 0.1 * 0.5 / 3.0);
        // A command change of norm 0.1 (0.06, 0.08, 0) against the previous command:
        // 0.1 g(1) = 0.05.
        let (u, prev) = ([0.36, -0.42, 0.5], [0.3, -0.5, 0.5]);
        close(reward_terms(&w, 0.0, &zero, &u, &prev)[2], 0.05);
        // All three: 1 - 0.4 - 0.0166667 - 0.05 = 0.5333333.
        let t = reward_terms(&w, 0.02, &j, &u, &prev);
        close(reward(&t), 1.0 - 0.4 - 0.1 * 0.5 / 3.0 - 0.05);
        // Huge errors approach, but never pass, the sum of the weights: reward >= 0.
        let big = [10.0; 3];
        let t = reward_terms(&w, 100.0, &big, &big, &[-10.0; 3]);
        assert!(reward(&t) > 0.0 && reward(&t) < 1e-4, "{t:?}");
    }
}
