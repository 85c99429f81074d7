//! Tests of the plant's internals: the derivative against its own transcription of the
//! model ([`oracle`]), determinism.

mod oracle;

use super::Plant;
use crate::params::PlantParams;

#[test]
fn step_is_deterministic() {
    let run = || {
        let mut plant = Plant::new(PlantParams::default()).unwrap();
        for k in 0..300 {
            let t = k as f64 * 0.01;
            plant
                .step(&[(2.0 * t).sin(), (3.0 * t).cos(), 0.8])
                .unwrap();
        }
        plant.state().to_vector().map(f64::to_bits)
    };
    assert_eq!(run(), run());
}
