//! The reward's figures, measured on closed-loop rollouts of TDCSA-ISS in residual
//! mode on the RL training scenarios (`excavator_gym.scenarios.TRAIN_SCENARIOS`, written
//! out below), and the claim that the tracking reward sees sub-centimetre differences:
//! a 0.5 cm better RMS vertical error moves the mean return by more than std-0.3 Gaussian
//! exploration of the residual does (its mean cost and its spread over episodes).
//!
//! Each kind's return is computed from the same rollouts (the reward does not act on the
//! plant): `reward::reward_terms` over the recorded vertical error, joint errors and
//! commands. The 0.5 cm improvement is the baseline's own error sequence scaled by
//! `1 - 0.5 cm / RMS` (to zero where the RMS is below 0.5 cm, so the improvement is at most
//! 0.5 cm: the claim is tested conservatively). Prints the table of docs/task.md#reward:
//! `cargo test --release -p excavator-baselines --test all reward_scale:: -- --nocapture`.

use excavator_baselines::{make, BaselineConfig, ClosedLoop, Residual};
use excavator_env::task::reward::{reward, reward_terms};
use excavator_env::task::{RewardKind, RewardWeights, Scenario};
use excavator_env::Randomization;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// `excavator_gym.scenarios.TRAIN_SCENARIOS`: three free-space and three gravel lines with
/// the training randomisation (`TRAIN_RANDOMIZATION`).
fn train_scenarios() -> Vec<Scenario> {
    let rz = Randomization {
        front_mass_rel: 0.2,
        bulk_modulus_rel: 0.35,
        payload_kg: [0.0, 600.0],
        valve_gain_rel: 0.1,
        friction_rel: 0.2,
    };
    let lines = [
        ("free-m30", None),
        ("free-0", None),
        ("free-p30", None),
        ("gravel-0", None),
        ("gravel-0", Some(-20.0)),
        ("gravel-0", Some(20.0)),
    ];
    lines
        .iter()
        .map(|(preset, incline)| {
            let mut s = Scenario::preset(preset).unwrap();
            if let Some(i) = incline {
                s.line.incline_deg = *i;
            }
            s.randomization = rz.clone();
            s
        })
        .collect()
}

/// One rollout's per-step record: vertical error (m), joint errors (rad), command.
struct Rollout {
    vertical: Vec<f64>,
    joint: Vec<[f64; 3]>,
    command: Vec<[f64; 3]>,
    terminated: bool,
}

impl Rollout {
    fn rms_cm(&self) -> f64 {
        let s: f64 = self.vertical.iter().map(|e| e * e).sum();
        100.0 * (s / self.vertical.len() as f64).sqrt()
    }

    /// The return under `w` with the vertical errors multiplied by `scale`.
    fn ret(&self, w: &RewardWeights, scale: f64) -> f64 {
        let mut prev = [0.0; 3];
        let mut total = 0.0;
        for k in 0..self.vertical.len() {
            let t = reward_terms(
                w,
                scale * self.vertical[k],
                &self.joint[k],
                &self.command[k],
                &prev,
            );
            total += reward(&t);
            prev = self.command[k];
        }
        total
    }
}

/// TDCSA-ISS in residual mode with i.i.d. Gaussian residual actions of std `sigma`
/// (clipped to [-1, 1]; noise seed `noise_seed`) on `sc` with episode seed `seed`.
fn rollout(sc: &Scenario, seed: u64, sigma: f64, noise_seed: u64) -> Rollout {
    let c = make("tdcsa-iss", &BaselineConfig::default(), 0.01).unwrap();
    let (mut lp, _) = ClosedLoop::new(sc.clone(), seed, Some(c), Residual::default()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(noise_seed);
    let mut r = Rollout {
        vertical: vec![],
        joint: vec![],
        command: vec![],
        terminated: false,
    };
    loop {
        let mut a = [0.0; 3];
        for x in a.iter_mut() {
            // Box-Muller: one standard normal from two uniforms.
            let u1: f64 = rng.random::<f64>().max(f64::MIN_POSITIVE);
            let u2: f64 = rng.random();
            let n = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
            *x = (sigma * n).clamp(-1.0, 1.0);
        }
        let s = lp.step(&a).unwrap();
        r.vertical.push(s.result.info.vertical_error_m);
        r.joint.push(s.result.info.joint_error_rad);
        r.command.push(s.command);
        if s.result.terminated || s.result.truncated {
            r.terminated = s.result.terminated;
            return r;
        }
    }
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

fn sd(v: &[f64]) -> f64 {
    let m = mean(v);
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
}

#[test]
fn a_half_centimetre_moves_the_tracking_return_more_than_exploration_noise() {
    let sigmas = [0.3, 0.37, 1.0];
    let mut base = vec![];
    let mut noisy: Vec<Vec<Rollout>> = sigmas.iter().map(|_| vec![]).collect();
    for sc in train_scenarios() {
        for seed in 0..2u64 {
            let b = rollout(&sc, seed, 0.0, 0);
            let n: Vec<Rollout> = sigmas
                .iter()
                .map(|&s| rollout(&sc, seed, s, 1000 + seed))
                .collect();
            // An episode on which the baseline itself fails says nothing of the reward's
            // scale (train_residual and train_sb3 leave such draws out of their score).
            if b.terminated || n.iter().any(|r| r.terminated) {
                continue;
            }
            base.push(b);
            for (i, r) in n.into_iter().enumerate() {
                noisy[i].push(r);
            }
        }
    }
    assert!(base.len() >= 8, "only {} usable episodes", base.len());
    let rms: Vec<f64> = base.iter().map(Rollout::rms_cm).collect();
    println!(
        "{} episodes of TDCSA-ISS, 900 steps each, mean RMS vertical error {:.3} cm",
        base.len(),
        mean(&rms)
    );
    println!("| reward | TDCSA-ISS return | perfect vertical tracking adds | 0.5 cm better RMS adds | std-0.3 noise costs (sd) | std 0.37 | std 1 |");
    println!("|---|---|---|---|---|---|---|");
    let mut margin = vec![];
    for kind in RewardKind::ALL {
        let w = RewardWeights::of(kind);
        let r0: Vec<f64> = base.iter().map(|r| r.ret(&w, 1.0)).collect();
        let perfect: Vec<f64> = base
            .iter()
            .zip(&r0)
            .map(|(r, r0)| r.ret(&w, 0.0) - r0)
            .collect();
        let better: Vec<f64> = base
            .iter()
            .zip(&r0)
            .zip(&rms)
            .map(|((r, r0), rms)| r.ret(&w, (1.0 - 0.5 / rms).max(0.0)) - r0)
            .collect();
        let cost: Vec<Vec<f64>> = noisy
            .iter()
            .map(|n| {
                n.iter()
                    .zip(&r0)
                    .map(|(r, r0)| r0 - r.ret(&w, 1.0))
                    .collect()
            })
            .collect();
        println!(
            "| `{}` | {:.1} | {:.1} | {:.1} | {:.1} ({:.1}) | {:.1} | {:.1} |",
            kind.name(),
            mean(&r0),
            mean(&perfect),
            mean(&better),
            mean(&cost[0]),
            sd(&cost[0]),
            mean(&cost[1]),
            mean(&cost[2])
        );
        margin.push((kind, mean(&better), mean(&cost[0]), sd(&cost[0])));
    }
    let (_, better, noise, spread) = margin[0];
    assert_eq!(margin[0].0, RewardKind::Tracking);
    assert!(
        better > noise && better > spread,
        "tracking reward: 0.5 cm better adds {better:.1}, std-0.3 noise costs {noise:.1} (sd {spread:.1})"
    );
}
