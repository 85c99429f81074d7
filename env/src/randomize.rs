//! Domain randomisation of plant parameters from a seeded, portable RNG.
//!
//! Use [`rand_chacha::ChaCha8Rng`]: its stream is specified and stable across rand
//! versions, unlike `StdRng`.

use crate::params::PlantParams;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Ranges of parameter variation. Relative ranges `r` draw a factor uniformly in
/// `[1 - r, 1 + r]`; zero disables a variation. The default varies nothing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Randomization {
    /// Relative variation of each link's mass and inertia (drawn per link), 1.
    pub front_mass_rel: f64,
    /// Payload range `[min, max]`, kg.
    pub payload_kg: [f64; 2],
    /// Relative variation of the effective bulk modulus (oil temperature and air), 1.
    pub bulk_modulus_rel: f64,
    /// Relative variation of each valve's metering areas (drawn per valve), 1.
    pub valve_gain_rel: f64,
    /// Relative variation of each cylinder's friction forces (drawn per cylinder), 1.
    pub friction_rel: f64,
}

fn factor<R: Rng + ?Sized>(rng: &mut R, r: f64) -> f64 {
    if r > 0.0 {
        rng.random_range(1.0 - r..=1.0 + r)
    } else {
        1.0
    }
}

impl Randomization {
    /// Checks the ranges against their declarations: relative ranges in [0, 1), the
    /// payload range `[min, max]` within [0, 5000] kg and ordered.
    pub fn validate(&self) -> Result<(), crate::ParamError> {
        use crate::params::check::{check, End, Range};
        const REL: Range = Range::new(
            End::Closed(0.0),
            End::Open(1.0),
            "1",
            "admissible: a factor in [1 - r, 1 + r] stays positive",
        );
        const PAYLOAD: Range = Range::up_to(5000.0, "kg", "the scenario's payload_kg range");
        for (field, r) in [
            ("front_mass_rel", self.front_mass_rel),
            ("bulk_modulus_rel", self.bulk_modulus_rel),
            ("valve_gain_rel", self.valve_gain_rel),
            ("friction_rel", self.friction_rel),
        ] {
            check(&format!("randomization.{field}"), r, REL)?;
        }
        let [a, b] = self.payload_kg;
        check("randomization.payload_kg[0]", a, PAYLOAD)?;
        check("randomization.payload_kg[1]", b, PAYLOAD)?;
        check(
            "randomization.payload_kg[1]",
            b,
            Range::new(
                End::Closed(a),
                End::Unbounded,
                "kg",
                "must be >= payload_kg[0]",
            ),
        )
    }

    /// A copy of `base` with parameters drawn from these ranges. Always draws the same
    /// number of values in the same order, so one seed gives one parameter set.
    pub fn apply<R: Rng + ?Sized>(&self, base: &PlantParams, rng: &mut R) -> PlantParams {
        let mut p = base.clone();
        let m = &mut p.mechanics;
        for link in [&mut m.boom, &mut m.arm, &mut m.bucket] {
            let f = factor(rng, self.front_mass_rel);
            link.mass_kg *= f;
            link.inertia_kgm2 *= f;
        }
        let [a, b] = self.payload_kg;
        m.payload_kg += if b > a { rng.random_range(a..=b) } else { a };
        p.hydraulics.bulk_modulus_pa *= factor(rng, self.bulk_modulus_rel);
        for v in &mut p.hydraulics.valves {
            let f = factor(rng, self.valve_gain_rel);
            v.meter_in_area_m2 *= f;
            v.meter_out_area_m2 *= f;
        }
        let a = &mut p.actuators;
        for c in [&mut a.boom, &mut a.arm, &mut a.bucket] {
            let f = factor(rng, self.friction_rel);
            c.coulomb_friction_n *= f;
            c.static_friction_n *= f;
            c.viscous_friction_nspm *= f;
        }
        p
    }
}
