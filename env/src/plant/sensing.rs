//! Sensing: resolver-quantised joint angles, pistons from the measured angles, pressure
//! transducers.

use super::Plant;
use rand::Rng;
use rand_distr::{Distribution, Normal};

/// What the sensors report at a control instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Measurement {
    /// Joint angles quantised by the resolvers (plus noise if configured), rad.
    pub q: [f64; 3],
    /// Piston displacements computed from the measured angles, m.
    pub piston: [f64; 3],
    /// Head-side pressures, Pa.
    pub p_head: [f64; 3],
    /// Rod-side pressures, Pa.
    pub p_rod: [f64; 3],
    /// Pump pressures, Pa.
    pub p_pump: [f64; 2],
}

impl Plant {
    /// Sensor readings at the current state: resolver-quantised angles (with optional
    /// Gaussian noise drawn from `rng`), piston displacements computed from them through
    /// the cylinder geometry, and pressures (with optional noise).
    pub fn measure<R: Rng + ?Sized>(&self, rng: &mut R) -> Measurement {
        let s = &self.model.params.sensors;
        let res = 2.0 * std::f64::consts::PI / (1u64 << s.resolver_bits) as f64;
        let mut q = self.state.mech.q;
        if s.angle_noise_rad > 0.0 {
            let n = Normal::new(0.0, s.angle_noise_rad).expect("validated sigma");
            for v in &mut q {
                *v += n.sample(rng);
            }
        }
        let q = q.map(|v| (v / res).round() * res);
        let piston = [0, 1, 2].map(|i| {
            self.model
                .linkage
                .piston_geom(i, q[i])
                .map_or(f64::NAN, |g| g.0)
        });
        let mut m = Measurement {
            q,
            piston,
            p_head: self.state.hyd.p_head,
            p_rod: self.state.hyd.p_rod,
            p_pump: self.state.hyd.p_pump,
        };
        if s.pressure_noise_pa > 0.0 {
            let n = Normal::new(0.0, s.pressure_noise_pa).expect("validated sigma");
            for v in m
                .p_head
                .iter_mut()
                .chain(m.p_rod.iter_mut())
                .chain(m.p_pump.iter_mut())
            {
                *v += n.sample(rng);
            }
        }
        m
    }

    /// Resolver resolution, rad per count.
    pub fn resolver_resolution(&self) -> f64 {
        2.0 * std::f64::consts::PI / (1u64 << self.model.params.sensors.resolver_bits) as f64
    }
}
