//! Open-loop figures of the hydraulic plant for both circuits: stop-to-stop cycle times
//! at full command from the opposite end stop (under gravity, other joints at the default
//! posture), the boom start lag, pump rest pressures and the substep.
//!
//! `cargo run --release -p excavator-env --example cycle_times`
use excavator_env::open_loop::cycle_time;
use excavator_env::params::{CircuitVariant, LINK_NAMES};
use excavator_env::{Plant, PlantParams};

fn main() {
    for variant in [CircuitVariant::Production, CircuitVariant::Paper] {
        let mut params = PlantParams::default();
        params.hydraulics.circuit = variant;
        let plant = Plant::new(params.clone()).unwrap();
        println!(
            "{variant:?}: {} substeps, rest pump pressures {:?} bar",
            plant.substep_ceiling(),
            plant.standby_pressure().map(|p| (p * 1e-4).round() / 10.0)
        );
        for (name, lam) in plant.stiffness_report() {
            println!("  {name}: {lam:.0} 1/s");
        }
        for (link, name) in LINK_NAMES.iter().enumerate() {
            for extend in [true, false] {
                let t = cycle_time(&params, link, extend).unwrap();
                let dir = if extend { "extend" } else { "retract" };
                println!("  {name} {dir}: {t:.2} s");
            }
        }
    }
}
