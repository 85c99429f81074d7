//! The boundary-layer regime behind the two ignored orderings of `tests/paper.rs`.
//! For three configurations, prints per free-space incline, for TDC, TDCSA-PDSS and
//! TDCSA-ISS: RMS, |mean| and PSD DC of the vertical error, its max, and the fraction of
//! control steps (all links) with the sliding variable outside the boundary layer
//! (|s| >= phi); then the ISS max on gravel and over the robustness variants
//! (front mass +/-20 %, 500 kg payload, bulk modulus -30 %, free and gravel).
//! 1. the defaults (`phi` = 5 mm/s, thinner than one resolver count of `e'` per period:
//!    the switching action is saturated most of the time, a relay);
//! 2. a boundary layer thick enough that `s` stays inside it (`phi` = 0.1 m/s,
//!    `Kw / (M_bar phi)` = 5 1/s, `lambda` = 10): the linear regime of eqs. 16-24;
//! 3. `phi` = 0.05 m/s, `Kw` = 0.0008 with `lambda` = 15, the value step 3 of the tuning
//!    procedure picks for PDSS at that layer.
//!
//! `cargo run --release -p excavator-baselines --example boundary_layer`
use excavator_baselines::{eval, BaselineConfig};
use excavator_env::task::Scenario;

fn variants(base: &Scenario) -> Vec<Scenario> {
    let mut v = Vec::new();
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
    v
}

fn main() {
    let mut linear = BaselineConfig::default();
    linear.gains.phi = [0.1; 3];
    linear.gains.kw = [5.0 * 0.008 * 0.1; 3];
    linear.gains.lambda = [10.0; 3];
    let mut mid = BaselineConfig::default();
    mid.gains.phi = [0.05; 3];
    mid.gains.kw = [0.0008; 3];
    mid.gains.lambda = [15.0; 3];
    for (name, cfg) in [("defaults", BaselineConfig::default()), ("phi 0.1, Kw 0.004, lambda 10", linear), ("phi 0.05, Kw 0.0008, lambda 15", mid)] {
        println!("== {name}");
        println!("incline controller   RMS cm  |mean| cm  PSD DC   max cm  outside layer");
        for inc in [-30.0, 0.0, 30.0] {
            for c in ["tdc", "tdcsa-pdss", "tdcsa-iss"] {
                let r = eval::run_named(c, &cfg, &Scenario::free_space(inc), 0, true).unwrap();
                let m = &r.metrics;
                let n = r.series.len() as f64 * 3.0;
                let out = if c == "tdc" { 0.0 } else { r.series.iter().map(|x| (0..3).filter(|&j| x.diag.sliding[j].abs() >= cfg.gains.phi[j]).count() as f64).sum::<f64>() / n };
                println!("{inc:+6.0}  {c:11} {:7.2} {:9.3} {:8.3} {:8.2} {:9.0} %", m.rms_vertical_error_cm, m.mean_vertical_error_cm.abs(), m.psd_dc, m.max_abs_vertical_error_cm, out * 100.0);
            }
        }
        let (mut gravel, mut robust): (f64, f64) = (0.0, 0.0);
        for inc in [-30.0, 0.0, 30.0] {
            for base in [Scenario::free_space(inc), Scenario::gravel(inc)] {
                if base.name.starts_with("gravel") {
                    gravel = gravel.max(eval::run_named("tdcsa-iss", &cfg, &base, 0, false).unwrap().metrics.max_abs_vertical_error_cm);
                }
                for s in variants(&base) {
                    robust = robust.max(eval::run_named("tdcsa-iss", &cfg, &s, 0, false).unwrap().metrics.max_abs_vertical_error_cm);
                }
            }
        }
        println!("ISS max on gravel {gravel:.2} cm (test: <= 4), over the robustness variants {robust:.2} cm (test: <= 6)");
    }
}
