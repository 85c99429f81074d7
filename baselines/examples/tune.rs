//! The tuning procedure of `src/gains.rs`, step by step, on the free-space lines at -30,
//! 0 and +30 deg, each with the nominal plant and four variations (front mass +/-20 %,
//! 500 kg payload, bulk modulus -30 %); objective: the mean RMS vertical error over the 15
//! runs plus a quarter of the worst max |vertical error|:
//! 1. `M_bar` and `omega` with TDC; 2. `Kw` and `phi` with TDCSA-ISS; 3. `lambda` with
//! TDCSA-PDSS; 4. the time-lag boost and its decay with TDCSA-ISS.
//! `cargo run --release -p excavator-baselines --example tune`
use excavator_baselines::{eval, BaselineConfig};
use excavator_env::task::Scenario;

fn variants() -> Vec<Scenario> {
    let mut v = Vec::new();
    for inc in [-30.0, 0.0, 30.0] {
        let base = Scenario::free_space(inc);
        v.push(base.clone());
        for f in [1.2, 0.8] {
            let mut s = base.clone();
            for l in [&mut s.plant.mechanics.boom, &mut s.plant.mechanics.arm, &mut s.plant.mechanics.bucket] {
                l.mass_kg *= f;
                l.inertia_kgm2 *= f;
            }
            v.push(s);
        }
        let mut s = base.clone();
        s.payload_kg = 500.0;
        v.push(s);
        let mut s = base.clone();
        s.plant.hydraulics.bulk_modulus_pa *= 0.7;
        v.push(s);
    }
    v
}

fn score(ctrl: &str, cfg: &BaselineConfig) -> (f64, f64) {
    let runs = variants();
    let mut rms = 0.0;
    let mut worst: f64 = 0.0;
    for s in &runs {
        let m = eval::run_named(ctrl, cfg, s, 0, false).unwrap().metrics;
        rms += m.rms_vertical_error_cm / runs.len() as f64;
        worst = worst.max(m.max_abs_vertical_error_cm);
    }
    (rms + 0.25 * worst, worst)
}

fn best<F: Fn(&mut BaselineConfig, f64, f64)>(ctrl: &str, base: &BaselineConfig, a: &[f64], b: &[f64], set: F) -> BaselineConfig {
    let mut top: Option<(f64, f64, BaselineConfig, f64, f64)> = None;
    for &x in a {
        for &y in b {
            let mut c = base.clone();
            set(&mut c, x, y);
            let (rms, worst) = score(ctrl, &c);
            if top.as_ref().is_none_or(|t| rms < t.0) {
                top = Some((rms, worst, c, x, y));
            }
        }
    }
    let (rms, worst, c, x, y) = top.unwrap();
    println!("{ctrl}: best ({x}, {y}): objective {rms:.3} cm, worst max {worst:.2} cm");
    c
}

fn main() {
    let mut cfg = BaselineConfig::default();
    cfg = best("tdc", &cfg, &[0.002, 0.003, 0.005, 0.008], &[4.0, 6.0, 8.0, 10.0, 12.0], |c, m, w| {
        c.gains.m_bar = [m; 3];
        c.gains.omega = [w; 3];
    });
    cfg = best("tdcsa-iss", &cfg, &[0.0005, 0.001, 0.0015, 0.002, 0.003], &[0.003, 0.005, 0.01, 0.02, 0.04], |c, k, p| {
        c.gains.kw = [k; 3];
        c.gains.phi = [p; 3];
    });
    cfg = best("tdcsa-pdss", &cfg, &[1.0, 2.0, 4.0, 7.0, 10.0, 15.0], &[0.0], |c, l, _| c.gains.lambda = [l; 3]);
    cfg = best("tdcsa-iss", &cfg, &[0.0, 0.05, 0.1, 0.15, 0.2, 0.3], &[0.2, 0.5, 1.0], |c, b, d| {
        c.compensators.time_lag_boost = [b, b, 0.0];
        c.compensators.decay_s = d;
    });
    println!("{}", toml::to_string(&cfg).unwrap());
}
