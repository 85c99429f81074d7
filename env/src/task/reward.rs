//! The reward of a step: one minus weighted, bounded costs of the true vertical error, the
//! joint errors and the command rate ([`RewardWeights`]), and the named reward kinds that
//! set their defaults ([`RewardKind`]).
//!
//! Why the default changed: with the first reward ([`RewardKind::V0`], a 2 cm
//! vertical scale and a 0.1 command-rate weight) a 0.5 cm better RMS error moved an
//! episode's return by less than std-0.3 exploration noise did, so returns mostly
//! reflected the randomised draw and the noise. [`RewardKind::Tracking`] sets the vertical
//! scale to the tracking that matters (5 mm: TDCSA-ISS's RMS error on the training draws is
//! 0.4-0.5 cm, the target a little over half of it) and gives the joint and command-rate
//! terms a twentieth each. `baselines/tests/reward_scale.rs` measures both on closed-loop
//! rollouts and asserts the new one's margin; docs/task.md#reward has its figures.

use serde::{Deserialize, Serialize};

/// Which reward an episode computes. Both are `1 - sum` of the three bounded costs of
/// [`RewardWeights`]; the kind sets the weights' and scales' defaults (fields given in the
/// scenario override them), and a scenario document whose `reward.kind` differs from its
/// base's replaces the base's reward section instead of merging into it, as a contact of
/// another `mode` does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RewardKind {
    /// The default since the learning benchmark: vertical weight 0.9 at a 5 mm scale, joint 0.05 at
    /// 1 deg, command rate 0.05 at 0.2. A 0.5 cm better RMS error moves the return by
    /// more than std-0.3 exploration noise does (`baselines/tests/reward_scale.rs`).
    #[default]
    Tracking,
    /// The first reward, kept for comparison: vertical 0.8 at 2 cm, joint 0.1 at 2 deg,
    /// command rate 0.1 at 0.1.
    V0,
}

impl RewardKind {
    /// Every kind, for documentation and tests.
    pub const ALL: [RewardKind; 2] = [RewardKind::Tracking, RewardKind::V0];

    /// The kind's name in a scenario (`reward.kind`).
    pub fn name(self) -> &'static str {
        match self {
            RewardKind::Tracking => "tracking",
            RewardKind::V0 => "v0",
        }
    }
}

/// Weights and scales of the reward terms (see [`crate::task::Episode`]). Each term is
/// `weight * g(x)` with `g(x) = x^2 / (1 + x^2)` in [0, 1) of its error over its scale, so
/// with weights summing to at most 1 the reward `1 - sum` lies in [0, 1]: it is positive,
/// so ending an episode early never pays. The defaults are those of `kind`
/// ([`RewardWeights::of`]); a field given in a scenario overrides its kind's default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(from = "RewardDoc")]
pub struct RewardWeights {
    /// The named reward whose defaults the other fields start from. Default `tracking`.
    pub kind: RewardKind,
    /// Weight of the vertical (surface-normal) tip error term, 1. Default 0.9 (`v0`: 0.8).
    pub vertical_weight: f64,
    /// Scale of the vertical tip error, m. Default 0.005 (estimated: TDCSA-ISS's RMS error
    /// on the training draws is 0.4-0.5 cm, so the errors a policy must tell apart lie
    /// around this scale, where `g` is steepest); `v0`: 0.02 (an error of 2 cm costs half
    /// the weight, the paper's 4 cm band 80 % of it).
    pub vertical_scale_m: f64,
    /// Weight of the joint-error term (mean over boom, arm, bucket), 1. Default 0.05
    /// (`v0`: 0.1).
    pub joint_weight: f64,
    /// Scale of each joint error, deg. Default 1 (TDCSA-ISS's arm error on the training
    /// draws is 0.9 deg RMS); `v0`: 2 (the arm's error scale in the paper's Figs. 12-15).
    pub joint_scale_deg: f64,
    /// Weight of the command-rate term, 1. Default 0.05 (`v0`: 0.1).
    pub command_rate_weight: f64,
    /// Scale of the command change per step (Euclidean norm over the three valves), 1.
    /// Default 0.2 (estimated: TDCSA-ISS's command changes by 0.1 RMS per step, by 0.24
    /// under std-0.3 residual exploration); `v0`: 0.1.
    pub command_rate_scale: f64,
}

impl RewardWeights {
    /// The weights and scales of a named reward.
    pub fn of(kind: RewardKind) -> Self {
        match kind {
            RewardKind::Tracking => Self {
                kind,
                vertical_weight: 0.9,
                vertical_scale_m: 0.005,
                joint_weight: 0.05,
                joint_scale_deg: 1.0,
                command_rate_weight: 0.05,
                command_rate_scale: 0.2,
            },
            RewardKind::V0 => Self {
                kind,
                vertical_weight: 0.8,
                vertical_scale_m: 0.02,
                joint_weight: 0.1,
                joint_scale_deg: 2.0,
                command_rate_weight: 0.1,
                command_rate_scale: 0.1,
            },
        }
    }
}

impl Default for RewardWeights {
    fn default() -> Self {
        Self::of(RewardKind::default())
    }
}

/// A reward section as a scenario writes it: any field may be missing, and the missing
/// ones take the defaults of its `kind` (not of the default kind).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RewardDoc {
    #[serde(default)]
    kind: RewardKind,
    vertical_weight: Option<f64>,
    vertical_scale_m: Option<f64>,
    joint_weight: Option<f64>,
    joint_scale_deg: Option<f64>,
    command_rate_weight: Option<f64>,
    command_rate_scale: Option<f64>,
}

impl From<RewardDoc> for RewardWeights {
    fn from(d: RewardDoc) -> Self {
        let w = RewardWeights::of(d.kind);
        Self {
            kind: d.kind,
            vertical_weight: d.vertical_weight.unwrap_or(w.vertical_weight),
            vertical_scale_m: d.vertical_scale_m.unwrap_or(w.vertical_scale_m),
            joint_weight: d.joint_weight.unwrap_or(w.joint_weight),
            joint_scale_deg: d.joint_scale_deg.unwrap_or(w.joint_scale_deg),
            command_rate_weight: d.command_rate_weight.unwrap_or(w.command_rate_weight),
            command_rate_scale: d.command_rate_scale.unwrap_or(w.command_rate_scale),
        }
    }
}

/// The weighted costs `[vertical, joint, command rate]` of a step, each
/// `weight * g(error / scale)` with `g(x) = x^2 / (1 + x^2)`: `vertical` is the true tip
/// distance above the task line (m), `joint_err` the reference minus the true joint
/// angles (rad), `u` the step's command and `prev_u` the one before.
pub fn reward_terms(
    w: &RewardWeights,
    vertical: f64,
    joint_err: &[f64; 3],
    u: &[f64; 3],
    prev_u: &[f64; 3],
) -> [f64; 3] {
    let g = |x: f64| {
        let x2 = x * x;
        // x^2 / (1 + x^2) is NaN for an infinite x (inf / inf); its limit is 1.
        if x2.is_finite() {
            x2 / (1.0 + x2)
        } else {
            1.0
        }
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
pub fn reward(terms: &[f64; 3]) -> f64 {
    1.0 - terms.iter().sum::<f64>()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) {
        assert!((a - b).abs() < 1e-12, "{a} vs {b}");
    }

    #[test]
    fn costs_against_hand_values_with_the_v0_weights() {
        // g(x) = x^2 / (1 + x^2); weights 0.8 / 0.1 / 0.1, scales 2 cm, 2 deg, 0.1.
        let w = RewardWeights::of(RewardKind::V0);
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

    #[test]
    fn the_tracking_reward_sees_millimetres() {
        // Weights 0.9 / 0.05 / 0.05, scales 5 mm, 1 deg, 0.2.
        let w = RewardWeights::default();
        assert_eq!(w.kind, RewardKind::Tracking);
        let zero = [0.0; 3];
        // 5 mm costs half the vertical weight (0.45), 2.5 mm 0.9 g(0.5) = 0.18, so 2.5 mm
        // better is 0.27 per step: 243 over a 900-step episode, where v0 gave 0.8 (g(0.25)
        // - g(0.125)) = 0.035 per step.
        close(reward_terms(&w, 0.005, &zero, &zero, &zero)[0], 0.45);
        close(reward_terms(&w, -0.0025, &zero, &zero, &zero)[0], 0.18);
        let v0 = RewardWeights::of(RewardKind::V0);
        let d0 = reward_terms(&v0, 0.005, &zero, &zero, &zero)[0]
            - reward_terms(&v0, 0.0025, &zero, &zero, &zero)[0];
        close(d0, 0.8 * (1.0 / 17.0 - 1.0 / 65.0));
        // 1 deg of one joint: 0.05 g(1) / 3; a command change of norm 0.2: 0.05 g(1).
        let j = [0.0, 1f64.to_radians(), 0.0];
        close(reward_terms(&w, 0.0, &j, &zero, &zero)[1], 0.05 * 0.5 / 3.0);
        close(
            reward_terms(&w, 0.0, &zero, &[0.12, 0.16, 0.0], &zero)[2],
            0.025,
        );
        // Bounded for any input, infinite included: reward in [0, 1].
        let t = reward_terms(&w, f64::INFINITY, &[f64::MAX; 3], &[1.0; 3], &[-1.0; 3]);
        assert!((0.0..1e-3).contains(&reward(&t)), "{t:?}");
    }

    #[test]
    fn missing_fields_take_the_defaults_of_their_kind() {
        let v0: RewardWeights = serde_json::from_str(r#"{"kind": "v0"}"#).unwrap();
        assert_eq!(v0, RewardWeights::of(RewardKind::V0));
        let t: RewardWeights = serde_json::from_str(r#"{"vertical_scale_m": 0.01}"#).unwrap();
        assert_eq!(t.kind, RewardKind::Tracking);
        assert_eq!(t.vertical_scale_m, 0.01);
        assert_eq!(t.joint_weight, 0.05);
        // A round trip keeps every field; unknown kinds and keys are refused.
        let back: RewardWeights =
            serde_json::from_value(serde_json::to_value(&v0).unwrap()).unwrap();
        assert_eq!(back, v0);
        assert!(serde_json::from_str::<RewardWeights>(r#"{"kind": "dense"}"#).is_err());
        assert!(serde_json::from_str::<RewardWeights>(r#"{"vertical": 1}"#).is_err());
        for k in RewardKind::ALL {
            let s = serde_json::to_value(k).unwrap();
            assert_eq!(s, serde_json::Value::String(k.name().into()));
        }
    }

    #[test]
    fn a_scenario_selects_the_kind_by_name_over_a_base_of_either_kind() {
        use crate::task::Scenario;
        // Over a preset (tracking): the kind's section replaces the base's.
        let s = Scenario::from_text(r#"{"preset": "gravel-0", "reward": {"kind": "v0"}}"#).unwrap();
        assert_eq!(s.reward, RewardWeights::of(RewardKind::V0));
        // Fields over a v0 base merge into it and keep its kind and other defaults.
        let s = Scenario::from_text(
            r#"{"preset": {"reward": {"kind": "v0"}}, "reward": {"vertical_weight": 0.7}}"#,
        )
        .unwrap();
        let want = RewardWeights {
            vertical_weight: 0.7,
            ..RewardWeights::of(RewardKind::V0)
        };
        assert_eq!(s.reward, want);
        // Back to tracking from a v0 base: tracking's defaults, not v0's numbers.
        let s = Scenario::from_text(
            r#"{"preset": {"reward": {"kind": "v0"}}, "reward": {"kind": "tracking"}}"#,
        )
        .unwrap();
        assert_eq!(s.reward, RewardWeights::default());
    }
}
