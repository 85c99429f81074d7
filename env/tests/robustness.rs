//! 10,000 seeded random command sequences with saturations, rapid reversals, end stops
//! and hard ground: never a NaN, an infinity, a divergence or a panic.
//!
//! `make test` runs the first 1,000 sequences (about 14 s on 2 cores); the whole 10,000
//! (about 140 s) run with `make test-long`, i.e.
//! `cargo test --release -p excavator-env --test all robustness:: -- --ignored`.

use excavator_env::params::SoilParams;
use excavator_env::{Plant, PlantParams, Randomization};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Sequences of the full search (`make test-long`).
const SEQUENCES: u64 = 10_000;
/// Sequences of `make test`: the first tenth of the full search.
const QUICK_SEQUENCES: u64 = 1_000;
const STEPS: usize = 150;

fn sequence(seed: u64) -> Result<(), String> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let ranges = Randomization {
        front_mass_rel: 0.2,
        payload_kg: [0.0, 1000.0],
        bulk_modulus_rel: 0.3,
        valve_gain_rel: 0.2,
        friction_rel: 0.3,
    };
    let mut params = ranges.apply(&PlantParams::default(), &mut rng);
    let mut plant = Plant::new(params.clone()).map_err(|e| e.to_string())?;
    // Random posture; a third start right at an end of a stroke.
    let mut q = [0.0; 3];
    for (i, qi) in q.iter_mut().enumerate() {
        let [lo, hi] = plant.linkage().joint_range(i);
        let f: f64 = match rng.random_range(0..3) {
            0 => rng.random_range(0.0..0.01),
            1 => rng.random_range(0.99..1.0),
            _ => rng.random_range(0.0..1.0),
        };
        *qi = lo + (hi - lo) * f;
    }
    plant.reset(q).map_err(|e| e.to_string())?;
    // Soil: none, gravel or hard ground at any incline, up to 5 cm above the tip.
    let kind = rng.random_range(0..3);
    if kind > 0 {
        let tip = plant.outputs(&[0.0; 3]).tip;
        let mut soil = if kind == 1 {
            SoilParams::default()
        } else {
            SoilParams::hard()
        };
        soil.incline_rad = rng.random_range(-45f64..45.0).to_radians();
        soil.point_m = [tip[0], tip[1] - rng.random_range(-0.05..0.3)];
        params.soil = Some(soil);
        plant.set_soil(params.soil).map_err(|e| e.to_string())?;
    }
    let mut u = [0.0; 3];
    let mut hold = 0;
    for k in 0..STEPS {
        if hold == 0 {
            for v in &mut u {
                *v = match rng.random_range(0..4) {
                    0 => 1.0,
                    1 => -1.0,
                    2 => -*v, // rapid reversal
                    _ => rng.random_range(-1.0..=1.0),
                };
            }
            hold = rng.random_range(1..25);
        }
        hold -= 1;
        plant
            .step(&u)
            .map_err(|e| format!("seed {seed} step {k} u {u:?}: {e}"))?;
        let x = plant.state().to_vector();
        if x.iter().any(|v| !v.is_finite()) {
            return Err(format!("seed {seed} step {k}: non-finite state"));
        }
    }
    Ok(())
}

/// Runs sequences `0..n` on all cores (up to 8); the failures.
fn run(n: u64) -> Vec<String> {
    let threads = std::thread::available_parallelism()
        .map_or(2, |n| n.get())
        .min(8) as u64;
    std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                s.spawn(move || {
                    (0..n)
                        .filter(|i| i % threads == t)
                        .filter_map(|seed| sequence(seed).err())
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().expect("no panic"))
            .collect()
    })
}

fn assert_none_failed(n: u64) {
    let failures = run(n);
    assert!(
        failures.is_empty(),
        "{} of {n} sequences failed, first: {:?}",
        failures.len(),
        &failures[..failures.len().min(5)]
    );
}

#[test]
fn a_thousand_random_sequences_stay_finite() {
    assert_none_failed(QUICK_SEQUENCES);
}

#[test]
#[ignore = "the full 10,000-sequence search (~140 s on 2 cores): make test-long"]
fn ten_thousand_random_sequences_stay_finite() {
    assert_none_failed(SEQUENCES);
}
