//! The tuning procedure of `src/gains.rs`, step by step, on the training runs only
//! (`eval::training_runs(eval::TRAINING_MACHINES)`: free-space lines at -20, -10, +10 and
//! +20 deg and the training cuts, 5 and 15 cm into loose sand and gravel; each with the
//! nominal machine and 8 randomised machines drawn from `eval::training_ranges`, episode
//! seeds 1001-1008, which `excavator eval --seeds` never uses). The paper's grid, its
//! robustness variations, the held-out set, the validation cuts and the judging seeds
//! 1..=32 are never run here.
//!
//! A controller's objective counts the worst case: its mean RMS vertical error over the
//! 72 runs plus a quarter of its worst max |vertical error| over them; shared gains are
//! tuned on the sum of the objectives of every controller that shares them:
//! 1. `M_bar` and `omega` (`zeta = 1`) with TDC (the desired error dynamics, shared by all
//!    three controllers);
//! 2. `lambda = omega`, not tuned: with `zeta = 1`, `p^2 + Kv p + Kp = (p + omega)^2`, so
//!    `s = e' + omega e` obeys `s' + omega s = e'' + Kv e' + Kp e`: both sliding surfaces
//!    then encode TDC's desired error dynamics;
//! 3. `Kw` and `phi` (shared by TDCSA-PDSS and TDCSA-ISS, as in the paper) on the sum of
//!    the TDCSA-PDSS and TDCSA-ISS objectives;
//! 4. the time-lag boost and its decay (the compensators, shared by all three) on the sum
//!    of the TDC, TDCSA-PDSS and TDCSA-ISS objectives.
//!
//! Prints each step's grid, its choice and the resulting configuration as TOML.
//! `cargo run --release -p excavator-baselines --example tune`
use excavator_baselines::{eval, BaselineConfig};
use rayon::prelude::*;

/// One controller's figures over the training runs, cm.
struct Score {
    mean_rms: f64,
    worst_max: f64,
    over_6cm: usize,
    runs: usize,
}

fn score_one(ctrl: &str, cfg: &BaselineConfig) -> Score {
    let runs = eval::training_runs(eval::TRAINING_MACHINES);
    let m: Vec<(f64, f64)> = runs
        .par_iter()
        .map(|(s, seed)| {
            let m = eval::run_named(ctrl, cfg, s, *seed, false)
                .expect("a training run")
                .metrics;
            (m.rms_vertical_error_cm, m.max_abs_vertical_error_cm)
        })
        .collect();
    Score {
        mean_rms: m.iter().map(|x| x.0).sum::<f64>() / m.len() as f64,
        worst_max: m.iter().map(|x| x.1).fold(0.0, f64::max),
        over_6cm: m.iter().filter(|x| x.1 > 6.0).count(),
        runs: m.len(),
    }
}

/// Sum over `ctrls` of (mean RMS + a quarter of the worst max), cm.
fn objective(ctrls: &[&str], cfg: &BaselineConfig) -> (f64, Vec<Score>) {
    let scores: Vec<Score> = ctrls.iter().map(|c| score_one(c, cfg)).collect();
    let total = scores.iter().map(|s| s.mean_rms + 0.25 * s.worst_max).sum();
    (total, scores)
}

fn best<F: Fn(&mut BaselineConfig, f64, f64)>(
    ctrls: &[&str],
    base: &BaselineConfig,
    a: &[f64],
    b: &[f64],
    set: F,
) -> BaselineConfig {
    let mut top: Option<(f64, BaselineConfig, f64, f64)> = None;
    for &x in a {
        for &y in b {
            let mut c = base.clone();
            set(&mut c, x, y);
            let (obj, scores) = objective(ctrls, &c);
            let figs: Vec<String> = scores
                .iter()
                .map(|s| {
                    format!(
                        "rms {:.2} worst {:.2} >6cm {}/{}",
                        s.mean_rms, s.worst_max, s.over_6cm, s.runs
                    )
                })
                .collect();
            println!("  ({x}, {y}): objective {obj:.3} cm  [{}]", figs.join("; "));
            if top.as_ref().is_none_or(|t| obj < t.0) {
                top = Some((obj, c, x, y));
            }
        }
    }
    let (obj, c, x, y) = top.expect("a non-empty grid");
    println!(
        "{}: best ({x}, {y}): objective {obj:.3} cm",
        ctrls.join(" + ")
    );
    c
}

fn main() {
    let mut cfg = BaselineConfig::default();
    println!("step 1: M_bar x omega, TDC");
    cfg = best(
        &["tdc"],
        &cfg,
        &[0.002, 0.003, 0.004, 0.005, 0.006, 0.008],
        &[6.0, 7.0, 8.0, 9.0, 10.0, 12.0, 16.0],
        |c, m, w| {
            c.gains.m_bar = [m; 3];
            c.gains.omega = [w; 3];
        },
    );
    cfg.gains.lambda = cfg.gains.omega;
    println!("step 2: lambda = omega = {:?}", cfg.gains.lambda);
    println!("step 3: Kw x phi, TDCSA-PDSS + TDCSA-ISS");
    cfg = best(
        &["tdcsa-pdss", "tdcsa-iss"],
        &cfg,
        &[0.00002, 0.00005, 0.0001, 0.0002, 0.0005],
        &[0.05, 0.15, 0.3, 0.5, 1.0],
        |c, k, p| {
            c.gains.kw = [k; 3];
            c.gains.phi = [p; 3];
        },
    );
    println!("step 4: time-lag boost x decay, all three");
    cfg = best(
        &["tdc", "tdcsa-pdss", "tdcsa-iss"],
        &cfg,
        &[0.0, 0.05, 0.1, 0.2],
        &[0.2, 0.5, 1.0],
        |c, b, d| {
            c.compensators.time_lag_boost = [b, b, 0.0];
            c.compensators.decay_s = d;
        },
    );
    println!("{}", toml::to_string(&cfg).expect("a serialisable config"));
}
