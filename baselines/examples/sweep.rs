use excavator_baselines::{eval, BaselineConfig};
use excavator_env::task::Scenario;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let ctrl = args.get(1).cloned().unwrap_or("tdc".into());
    let inc: f64 = args.get(2).map(|s| s.parse().unwrap()).unwrap_or(0.0);
    for &m in &[0.002, 0.005, 0.01, 0.02, 0.05, 0.1] {
        for &w in &[3.0, 6.0, 10.0] {
            let mut cfg = BaselineConfig::default();
            cfg.gains.m_bar = [m; 3]; cfg.gains.omega = [w; 3]; cfg.gains.lambda = [w; 3];
            let mut s = Scenario::free_space(inc); s.limits.max_tracking_error_m = 100.0; s.limits.max_dig_depth_m = 100.0;
            let r = eval::run_named(&ctrl, &cfg, &s, 0, false).unwrap();
            let x = &r.metrics;
            println!("m {m:6.3} w {w:4.1}: max {:7.2} rms {:7.2} mean {:7.2} cm  jmax {:6.2} {:6.2} {:6.2} jrms {:6.2} {:6.2} {:6.2}", x.max_abs_vertical_error_cm, x.rms_vertical_error_cm, x.mean_vertical_error_cm, x.max_abs_joint_error_deg[0], x.max_abs_joint_error_deg[1], x.max_abs_joint_error_deg[2], x.rms_joint_error_deg[0], x.rms_joint_error_deg[1], x.rms_joint_error_deg[2]);
        }
    }
}
