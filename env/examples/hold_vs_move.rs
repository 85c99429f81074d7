//! Wall time of a 300 s hold against a 300 s moving run (the subnormal-slowdown check of
//! a hold must cost at most 1.3x the moving run).
//!
//! `cargo run --release -p excavator-env --example hold_vs_move [seconds] [repeats]`
//!
//! Hold: 1 s of full commands, then zero command for `seconds` (the decaying pilot and
//! spool states once went subnormal ~32 s after release). Move: `seconds` of the sine
//! commands of `excavator bench plant`. Each is run `repeats` times (default 3), in
//! alternation; the best time of each is reported with the ratio hold / move.
use excavator_env::{Plant, PlantParams};
use std::time::Instant;

fn hold(seconds: f64) -> f64 {
    let mut plant = Plant::new(PlantParams::default()).unwrap();
    for _ in 0..100 {
        plant.step(&[1.0, -1.0, 1.0]).unwrap();
    }
    let steps = (seconds / plant.control_period()).round() as u64;
    let start = Instant::now();
    for _ in 0..steps {
        plant.step(&[0.0; 3]).unwrap();
    }
    start.elapsed().as_secs_f64()
}

fn moving(seconds: f64) -> f64 {
    let mut plant = Plant::new(PlantParams::default()).unwrap();
    let dt = plant.control_period();
    let steps = (seconds / dt).round() as u64;
    let per_episode = (10.0 / dt) as u64;
    let posture = Plant::DEFAULT_POSTURE_DEG.map(f64::to_radians);
    let w = std::f64::consts::TAU;
    let start = Instant::now();
    for k in 0..steps {
        let t = (k % per_episode) as f64 * dt;
        if k % per_episode == 0 && k > 0 {
            plant.reset(posture).unwrap();
        }
        let u = [
            0.9 * (w * t / 6.0).sin(),
            0.8 * (w * t / 5.0).sin(),
            0.7 * (w * t / 3.0).sin(),
        ];
        plant.step(&u).unwrap();
    }
    start.elapsed().as_secs_f64()
}

fn main() {
    let seconds: f64 = std::env::args()
        .nth(1)
        .map(|s| s.parse().unwrap())
        .unwrap_or(300.0);
    let repeats: usize = std::env::args()
        .nth(2)
        .map(|s| s.parse().unwrap())
        .unwrap_or(3);
    let (mut h, mut m) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..repeats {
        h = h.min(hold(seconds));
        m = m.min(moving(seconds));
    }
    println!("{seconds} s simulated, best of {repeats}: hold {h:.3} s wall, move {m:.3} s wall, hold / move = {:.3}", h / m);
}
