//! The paper's incline trend (Lee & Chang 2002, section 4.3: TDC within 3 cm at -30 deg,
//! 6 cm at +30 deg) with and without the lowering stroke's valves: the
//! boom and arm holding valves and the class's EPPR and spool hysteresis (all on by
//! default), each alone and together, on the free-space lines at -30, 0 and
//! +30 deg. Prints each controller's max and RMS vertical error, cm.
//!
//! `cargo run --release -p excavator-baselines --example lowering_stroke`

use excavator_baselines::eval::run_named;
use excavator_baselines::BaselineConfig;
use excavator_env::params::PilotParams;
use excavator_env::task::Scenario;

fn main() {
    let cfg = BaselineConfig::default();
    let (he, hs) = (
        PilotParams::CLASS_EPPR_HYSTERESIS,
        PilotParams::CLASS_SPOOL_HYSTERESIS,
    );
    // (name, holding valves, EPPR hysteresis, spool hysteresis)
    let variants = [
        ("no holding valves", false, 0.0, 0.0),
        ("holding valves", true, 0.0, 0.0),
        ("holding + EPPR hysteresis", true, he, 0.0),
        ("holding + spool hysteresis", true, 0.0, hs),
        ("holding + both (default)", true, he, hs),
        ("both hysteresis, no holding", false, he, hs),
    ];
    println!("max / RMS vertical error, cm, free space (production circuit)");
    for (name, hold, e, s) in variants {
        for c in ["tdc", "tdcsa-pdss", "tdcsa-iss"] {
            let mut line = format!("{name:28} {c:11}");
            for inc in [-30.0, 0.0, 30.0] {
                let mut sc = Scenario::free_space(inc);
                let p = &mut sc.plant;
                p.hydraulics.holding.boom.enabled = hold;
                p.hydraulics.holding.arm.enabled = hold;
                p.pilot.eppr_hysteresis = e;
                p.pilot.spool_hysteresis = s;
                let r = run_named(c, &cfg, &sc, 0, false).expect("episode");
                let m = &r.metrics;
                line += &format!(
                    "  {inc:+3.0} deg {:5.2} / {:4.2}",
                    m.max_abs_vertical_error_cm, m.rms_vertical_error_cm
                );
            }
            println!("{line}");
        }
    }
}
