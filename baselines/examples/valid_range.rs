//! Where the tuned baselines hold 6 cm: TDCSA-ISS, TDCSA-PDSS and TDC with the default
//! gains on the corners of the randomisation (`eval::machine_ranges`) at the paper's
//! inclines: each link's mass and inertia x0.8 / x1 / x1.2, a payload of 0 or 500 kg and
//! the bulk modulus x0.7 to x1.3, valve gains and friction nominal, seed 0. Prints the
//! worst max |vertical error| per bulk-modulus factor, over the mass, payload and incline
//! corners, for each controller.
//!
//! With `grid`: TDC's worst over the bulk modulus x0.7 corners for every (`M_bar`, `omega`)
//! of the tuning's step-1 grid, each with its mean RMS over the same corners: whether any
//! gains of the grid hold 6 cm there.
//!
//! `cargo run --release -p excavator-baselines --example valid_range [-- grid]`
use excavator_baselines::eval::run_named;
use excavator_baselines::BaselineConfig;
use excavator_env::task::Scenario;
use rayon::prelude::*;

fn corners(bulk: f64) -> Vec<Scenario> {
    let mut runs = Vec::new();
    for inc in [-30.0, 0.0, 30.0] {
        for f in [0.8, 1.0, 1.2] {
            for pay in [0.0, 500.0] {
                let mut s = Scenario::free_space(inc);
                let m = &mut s.plant.mechanics;
                for l in [&mut m.boom, &mut m.arm, &mut m.bucket] {
                    l.mass_kg *= f;
                    l.inertia_kgm2 *= f;
                }
                s.payload_kg = pay;
                s.plant.hydraulics.bulk_modulus_pa *= bulk;
                runs.push(s);
            }
        }
    }
    runs
}

fn grid() {
    let runs = corners(0.7);
    for m_bar in [0.002, 0.003, 0.004, 0.005, 0.006, 0.008] {
        let mut line = format!("M_bar {m_bar}:");
        for omega in [4.0, 6.0, 7.0, 8.0, 9.0, 10.0, 12.0, 16.0] {
            let mut cfg = BaselineConfig::default();
            cfg.gains.m_bar = [m_bar; 3];
            cfg.gains.omega = [omega; 3];
            cfg.gains.lambda = [omega; 3];
            let r: Vec<(f64, f64)> = runs
                .par_iter()
                .map(|s| {
                    let m = run_named("tdc", &cfg, s, 0, false).expect("a run").metrics;
                    (m.max_abs_vertical_error_cm, m.rms_vertical_error_cm)
                })
                .collect();
            let worst = r.iter().map(|x| x.0).fold(0.0, f64::max);
            let rms = r.iter().map(|x| x.1).sum::<f64>() / r.len() as f64;
            line += &format!("  w {omega}: {worst:5.2} ({rms:.2})");
        }
        println!("{line}");
    }
}

fn main() {
    if std::env::args().nth(1).as_deref() == Some("grid") {
        return grid();
    }
    let cfg = BaselineConfig::default();
    let bulk = [0.7, 0.75, 0.8, 0.9, 1.0, 1.15, 1.3];
    for ctrl in ["tdcsa-iss", "tdcsa-pdss", "tdc"] {
        let mut line = format!("{ctrl:10}");
        for &b in &bulk {
            let runs = corners(b);
            let worst = runs
                .par_iter()
                .map(|s| {
                    run_named(ctrl, &cfg, s, 0, false)
                        .expect("a run")
                        .metrics
                        .max_abs_vertical_error_cm
                })
                .reduce(|| 0.0, f64::max);
            line += &format!("  bulk x{b}: {worst:5.2}");
        }
        println!("{line}");
    }
}
