//! Provisional tuning grid search (see `src/gains.rs`).
use excavator_baselines::{eval, BaselineConfig};
use excavator_env::task::Scenario;
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let ctrl = a.get(1).cloned().unwrap_or("tdcsa-iss".into());
    let mut res = vec![];
    for &m in &[0.003, 0.005, 0.008] { for &w in &[5.0, 7.0, 9.0] { for &kw in &[0.0005, 0.0015, 0.004] { for &phi in &[0.005, 0.015, 0.04] {
        let mut cfg = BaselineConfig::default();
        cfg.gains.m_bar = [m;3]; cfg.gains.omega=[w;3]; cfg.gains.lambda=[w;3]; cfg.gains.kw=[kw;3]; cfg.gains.phi=[phi;3];
        let mut worst: f64 = 0.0; let mut rms = 0.0;
        for inc in [-30.0, 0.0, 30.0] {
            let mut s = Scenario::free_space(inc); s.limits.max_tracking_error_m = 100.0; s.limits.max_dig_depth_m = 100.0;
            if let Ok(f) = std::env::var("VISC") { let f: f64 = f.parse().unwrap(); for c in [&mut s.plant.actuators.boom, &mut s.plant.actuators.arm, &mut s.plant.actuators.bucket] { c.viscous_friction_nspm *= f; } }
            let r = eval::run_named(&ctrl, &cfg, &s, 0, false).unwrap();
            worst = worst.max(r.metrics.max_abs_vertical_error_cm); rms += r.metrics.rms_vertical_error_cm / 3.0;
        }
        res.push((worst, rms, m, w, kw, phi));
    }}}}
    res.sort_by(|a, b| a.0.total_cmp(&b.0));
    for r in res.iter().take(8) { println!("max {:6.2} rms {:5.2}  m {} w {} kw {} phi {}", r.0, r.1, r.2, r.3, r.4, r.5); }
}
