//! The paper's grid on the paper's model (the base fixed, `switches.base_pitch = false`)
//! and on the default machine (the base free): max, RMS and mean vertical error (cm), PSD
//! DC (cm^2/Hz), max joint errors (deg); the numbers `tests/paper.rs` asserts or docs/results.md
//! reports.
//!
//! `cargo run --release -p excavator-baselines --example paper_model`
use excavator_baselines::eval::{default_grid, run_named};
use excavator_baselines::BaselineConfig;

fn main() {
    for fixed in [true, false] {
        println!(
            "{}",
            if fixed {
                "base fixed (the paper's model)"
            } else {
                "base free (the default machine)"
            }
        );
        for (c, mut s) in default_grid() {
            s.plant.switches.base_pitch = !fixed;
            let m = run_named(&c, &BaselineConfig::default(), &s, 0, false)
                .unwrap()
                .metrics;
            println!(
                "  {c:11} {:11} max {:5.2} rms {:5.3} mean {:+6.3} cm  dc {:7.4}  joints {:4.2} {:4.2} {:4.2} deg",
                s.name, m.max_abs_vertical_error_cm, m.rms_vertical_error_cm, m.mean_vertical_error_cm, m.psd_dc,
                m.max_abs_joint_error_deg[0], m.max_abs_joint_error_deg[1], m.max_abs_joint_error_deg[2]
            );
        }
    }
}
