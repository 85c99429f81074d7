//! Provisional tuning grid search (see `src/gains.rs`): for each candidate of the common
//! gains (`M_bar`, `omega` with `lambda = omega`, `Kw`, `phi`), runs TDC, TDCSA-PDSS and
//! TDCSA-ISS on the three free-space lines and prints the candidates by TDCSA-ISS's worst
//! max |vertical error|, with whether the paper's RMS ordering (ISS <= PDSS <= TDC on each
//! incline) holds.
use excavator_baselines::{eval, BaselineConfig};
use excavator_env::task::Scenario;
fn main() {
    let mut res = vec![];
    for &m in &[0.005, 0.008, 0.012] { for &w in &[5.0, 7.0, 9.0] { for &kw in &[0.0008, 0.0015, 0.003] { for &phi in &[0.003, 0.005, 0.01, 0.02] {
        let mut cfg = BaselineConfig::default();
        cfg.gains.m_bar = [m;3]; cfg.gains.omega=[w;3]; cfg.gains.lambda=[w;3]; cfg.gains.kw=[kw;3]; cfg.gains.phi=[phi;3];
        let mut worst: f64 = 0.0; let mut ordered = true; let mut rms_iss = 0.0;
        for inc in [-30.0, 0.0, 30.0] {
            let s = Scenario::free_space(inc);
            let r: Vec<_> = ["tdc", "tdcsa-pdss", "tdcsa-iss"].iter().map(|c| eval::run_named(c, &cfg, &s, 0, false).unwrap().metrics).collect();
            worst = worst.max(r[2].max_abs_vertical_error_cm);
            rms_iss += r[2].rms_vertical_error_cm / 3.0;
            ordered &= r[2].rms_vertical_error_cm <= r[1].rms_vertical_error_cm && r[1].rms_vertical_error_cm <= r[0].rms_vertical_error_cm;
        }
        res.push((worst, rms_iss, ordered, m, w, kw, phi));
    }}}}
    res.sort_by(|a, b| a.0.total_cmp(&b.0));
    for r in res.iter().take(15) { println!("iss max {:6.2} rms {:5.2} ordered {:5}  m {} w {} kw {} phi {}", r.0, r.1, r.2, r.3, r.4, r.5, r.6); }
}
