//! Provisional tuning grid search (see `src/gains.rs`).
use excavator_baselines::{eval, BaselineConfig};
use excavator_env::task::Scenario;
fn main() {
    let mut res = vec![];
    for &c in &[0.0, 0.1, 0.2, 0.3] { for &cb in &[0.0, 0.15] { for &dz in &[0.27, 0.3, 0.33] { for &eps in &[0.005, 0.02, 0.05] { for &decay in &[0.2, 0.5] {
        let mut cfg = BaselineConfig::default();
        cfg.gains.m_bar = [0.008;3]; cfg.gains.omega=[7.0;3]; cfg.gains.lambda=[7.0;3]; cfg.gains.kw=[0.0015;3]; cfg.gains.phi=[0.005;3];
        cfg.compensators.time_lag_boost = [c, c, cb]; cfg.compensators.dead_zone = [dz;3]; cfg.compensators.dead_zone_smoothing = eps; cfg.compensators.decay_s = decay;
        let mut worst: f64 = 0.0; let mut rms = 0.0;
        for s in [Scenario::free_space(-30.0), Scenario::free_space(0.0), Scenario::free_space(30.0), Scenario::gravel(-30.0), Scenario::gravel(0.0), Scenario::gravel(30.0)] {
            let mut s = s; s.limits.max_tracking_error_m = 100.0; s.limits.max_dig_depth_m = 100.0;
            let r = eval::run_named("tdcsa-iss", &cfg, &s, 0, false).unwrap();
            worst = worst.max(r.metrics.max_abs_vertical_error_cm); rms += r.metrics.rms_vertical_error_cm / 6.0;
        }
        res.push((worst, rms, c, cb, dz, eps, decay));
    }}}}}
    res.sort_by(|a, b| a.0.total_cmp(&b.0));
    for r in res.iter().take(8) { println!("max {:6.2} rms {:5.2}  boost {} bucket {} dz {} eps {} decay {}", r.0, r.1, r.2, r.3, r.4, r.5, r.6); }
}
