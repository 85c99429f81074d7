use excavator_baselines::{eval, BaselineConfig};
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let mut cfg = BaselineConfig::default();
    if args.len() > 1 { let m: f64 = args[1].parse().unwrap(); cfg.gains.m_bar = [m; 3]; }
    if args.len() > 2 { let w: f64 = args[2].parse().unwrap(); cfg.gains.omega = [w; 3]; cfg.gains.lambda = [w;3]; }
    if args.len() > 3 { let k: f64 = args[3].parse().unwrap(); cfg.gains.kw = [k; 3]; }
    if args.len() > 4 { let c: f64 = args[4].parse().unwrap(); cfg.compensators.time_lag_boost = [c, c, 0.0]; }
    for (c, s) in eval::default_grid() {
        let r = eval::run_named(&c, &cfg, &s, 0, false).unwrap();
        let m = &r.metrics;
        println!("{:11} {:10} max {:6.2} rms {:6.2} mean {:6.2} cm  joints {:5.2} {:5.2} {:5.2} deg  dc {:8.3} steps {} {:?}", c, s.name, m.max_abs_vertical_error_cm, m.rms_vertical_error_cm, m.mean_vertical_error_cm, m.max_abs_joint_error_deg[0], m.max_abs_joint_error_deg[1], m.max_abs_joint_error_deg[2], m.psd_dc, m.steps, r.termination);
    }
}
