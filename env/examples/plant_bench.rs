//! Plant timing and accuracy check without the server dependencies.
//!
//! `cargo run --release -p excavator-env --example plant_bench [seconds]`: control steps
//! per second of the same command mix as `excavator bench plant`; then the max joint
//! angle difference of a 10 s open-loop run against the same run with 4x finer substeps,
//! and a checksum of the final state (determinism).
use excavator_env::{Plant, PlantParams};
use std::time::Instant;

fn bench(seconds: f64) -> (f64, f64) {
    let mut plant = Plant::new(PlantParams::default()).unwrap();
    let steps = (seconds / plant.control_period()).round().max(1.0) as u64;
    for _ in 0..100 {
        plant.step(&[0.5, -0.5, 0.5]).unwrap();
    }
    plant
        .reset(Plant::DEFAULT_POSTURE_DEG.map(f64::to_radians))
        .unwrap();
    let start = Instant::now();
    let taken0 = plant.substeps_taken();
    excavator_env::open_loop::run_bench_mix(&mut plant, steps).unwrap();
    let sps = steps as f64 / start.elapsed().as_secs_f64();
    (sps, (plant.substeps_taken() - taken0) as f64 / steps as f64)
}

fn run(substeps: u32, soil: bool) -> Vec<[f64; 3]> {
    let mut p = PlantParams::default();
    p.integrator.substeps = substeps;
    p.soil = if soil {
        Some(excavator_env::params::SoilParams::default())
    } else {
        None
    };
    let mut plant = Plant::new(p).unwrap();
    let mut out = Vec::new();
    for k in 0..1000 {
        let t = k as f64 * 0.01;
        let u = [
            0.9 * (2.0 * t).sin(),
            0.8 * (3.0 * t).cos(),
            if (k / 50) % 2 == 0 { 1.0 } else { -0.7 },
        ];
        plant.step(&u).unwrap();
        out.push(plant.state().mech.q);
    }
    out
}

fn main() {
    let seconds: f64 = std::env::args()
        .nth(1)
        .map(|s| s.parse().unwrap())
        .unwrap_or(60.0);
    let n = Plant::new(PlantParams::default())
        .unwrap()
        .substep_ceiling();
    if seconds > 0.0 {
        let (sps, mean) = bench(seconds);
        println!("control steps / s {sps:.0}  (substeps {n}, mean {mean:.2} per step)");
    }
    if std::env::args().nth(2).as_deref() == Some("dump") {
        for q in run(n, false) {
            println!("{:.17e} {:.17e} {:.17e}", q[0], q[1], q[2]);
        }
    }
    if std::env::args().nth(2).as_deref() == Some("acc") {
        for soil in [true, false] {
            let coarse = run(n, soil);
            let fine = run(4 * n, soil);
            let err = coarse
                .iter()
                .zip(&fine)
                .flat_map(|(a, b)| (0..3).map(move |i| (a[i] - b[i]).abs()))
                .fold(0.0, f64::max);
            let last = coarse.last().unwrap();
            println!(
                "soil {soil}: 10 s open loop, {n} vs {} substeps: max joint angle diff {:.3e} deg; final q bits {:016x} {:016x} {:016x}",
                4 * n,
                err.to_degrees(),
                last[0].to_bits(),
                last[1].to_bits(),
                last[2].to_bits()
            );
        }
    }
}
