//! Soil cutting resistance: the fundamental earthmoving equation of Reece (1964) in the
//! form of McKyes (1985, "Soil Cutting and Tillage", ch. 4), for a cohesionless soil.
//!
//! A flat blade of width `w` with rake angle `beta` (between the blade face and the soil
//! surface behind it; 90 deg = a vertical blade) cutting a layer of depth `d` pushes a soil
//! wedge that fails along a plane at angle `rho` below the surface. With the soil's unit
//! weight `gamma`, internal friction angle `phi`, soil-tool friction angle `delta`, no
//! cohesion or adhesion (gravel) and a surcharge pressure `q` on the surface,
//!
//! `P = w (gamma d^2 N_gamma + q d N_q)`,
//! `N_gamma = (cot beta + cot rho) / (2 [cos(beta + delta) + sin(beta + delta) cot(rho + phi)])`,
//! `N_q = 2 N_gamma`,
//!
//! minimised over `rho` (the soil fails on the plane of least resistance). `P` acts on the
//! blade at `delta` from its normal: a component `P sin(beta + delta)` against the
//! direction of cutting and `P cos(beta + delta)` into the soil (down for
//! `beta + delta < 90 deg`). The factor is written here as
//! `N_gamma = (cot beta + cot rho) sin(rho + phi) / (2 sin(beta + delta + rho + phi))`,
//! valid while `beta + delta + rho + phi < 180 deg`.

use std::f64::consts::PI;

/// `N_gamma` for failure angle `rho`, or infinity outside the valid range.
fn n_gamma_at(beta: f64, phi: f64, delta: f64, rho: f64) -> f64 {
    let s = (beta + delta + rho + phi).sin();
    if rho <= 0.0 || beta + delta + rho + phi >= PI || s <= 0.0 {
        return f64::INFINITY;
    }
    (1.0 / beta.tan() + 1.0 / rho.tan()) * (rho + phi).sin() / (2.0 * s)
}

/// The wedge factor `N_gamma` minimised over the failure angle, with the minimising
/// `rho` (rad). Golden-section search on the bracket found by a coarse scan.
pub fn n_gamma(beta: f64, phi: f64, delta: f64) -> (f64, f64) {
    let hi = PI - beta - delta - phi;
    if hi <= 0.0 {
        return (f64::INFINITY, 0.0);
    }
    let n = 200;
    let mut best = (f64::INFINITY, 0.0);
    for k in 1..n {
        let rho = hi * k as f64 / n as f64;
        let v = n_gamma_at(beta, phi, delta, rho);
        if v < best.0 {
            best = (v, rho);
        }
    }
    let step = hi / n as f64;
    let (mut a, mut b) = ((best.1 - step).max(1e-9), (best.1 + step).min(hi - 1e-9));
    let g = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..60 {
        let c = b - g * (b - a);
        let d = a + g * (b - a);
        if n_gamma_at(beta, phi, delta, c) < n_gamma_at(beta, phi, delta, d) {
            b = d;
        } else {
            a = c;
        }
    }
    let rho = 0.5 * (a + b);
    (n_gamma_at(beta, phi, delta, rho), rho)
}

/// A table of `N_gamma` over the rake angle, for one soil, interpolated linearly: the
/// minimisation runs once per parameter set, not per derivative evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct CuttingTable {
    /// Smallest tabulated rake angle, rad.
    beta_min: f64,
    /// Largest tabulated rake angle, rad (2 deg short of where the wedge locks).
    beta_max: f64,
    /// `1 / step`, 1/rad.
    inv_step: f64,
    /// `N_gamma` at `beta_min + k step`.
    n: Vec<f64>,
    /// `delta`, rad.
    delta: f64,
    /// The largest tabulated `N_gamma`, 1.
    n_max: f64,
}

/// Rake angles are clamped to at least this, rad (5 deg): a blade lying almost flat on
/// the surface cuts nothing the wedge model describes.
pub const MIN_RAKE_RAD: f64 = 5.0 * PI / 180.0;

impl CuttingTable {
    /// Tabulates `N_gamma` for internal friction angle `phi` and soil-tool friction angle
    /// `delta` (rad) every 0.5 deg of rake angle.
    pub fn new(phi: f64, delta: f64) -> Self {
        let beta_min = MIN_RAKE_RAD;
        let beta_max = (PI - phi - delta - 2f64.to_radians()).max(beta_min + 1f64.to_radians());
        let step = 0.5f64.to_radians();
        let k = ((beta_max - beta_min) / step).ceil() as usize;
        let step = (beta_max - beta_min) / k as f64;
        let n: Vec<f64> = (0..=k)
            .map(|i| n_gamma(beta_min + i as f64 * step, phi, delta).0)
            .collect();
        let n_max = n.iter().copied().fold(0.0, f64::max);
        Self {
            n_max,
            beta_min,
            beta_max,
            inv_step: 1.0 / step,
            n,
            delta,
        }
    }

    /// `N_gamma` at rake angle `beta` (clamped to the tabulated range), 1.
    pub fn n_gamma(&self, beta: f64) -> f64 {
        let b = beta.clamp(self.beta_min, self.beta_max);
        let s = (b - self.beta_min) * self.inv_step;
        let i = (s as usize).min(self.n.len() - 2);
        let f = s - i as f64;
        self.n[i] + f * (self.n[i + 1] - self.n[i])
    }

    /// An upper bound on the blade force `P` of a cut of depth `d` (m) at any rake angle,
    /// N, and on its slope `dP/dd`, N/m (the largest tabulated `N_gamma`), for width `w`
    /// (m), unit weight `gamma` (N/m^3) and surcharge `q` (Pa). For the substep rule.
    pub fn force_bound(&self, d: f64, w: f64, gamma: f64, q: f64) -> (f64, f64) {
        let n = self.n_max;
        (
            w * n * (gamma * d * d + 2.0 * q * d),
            w * n * (2.0 * gamma * d + 2.0 * q),
        )
    }

    /// The blade force of a cut: `(against cutting, into the soil)`, N, for rake angle
    /// `beta` (rad), depth `d` (m), width `w` (m), unit weight `gamma` (N/m^3) and
    /// surcharge `q` (Pa). Zero for `d <= 0`.
    pub fn force(&self, beta: f64, d: f64, w: f64, gamma: f64, q: f64) -> (f64, f64) {
        if d <= 0.0 {
            return (0.0, 0.0);
        }
        let b = beta.clamp(self.beta_min, self.beta_max);
        let p = w * self.n_gamma(b) * (gamma * d * d + 2.0 * q * d);
        let (s, c) = (b + self.delta).sin_cos();
        (p * s, p * c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn deg(v: f64) -> f64 {
        v.to_radians()
    }

    #[test]
    fn vertical_smooth_wall_is_rankine_passive_pressure() {
        // beta = 90 deg, delta = 0: the wedge solution is Rankine's passive thrust
        // gamma d^2 Kp / 2 with Kp = tan^2(45 + phi/2), failure plane at 45 - phi/2.
        for phi in [30.0, 38.0, 42.0] {
            let (n, rho) = n_gamma(deg(90.0), deg(phi), 0.0);
            let kp = deg(45.0 + phi / 2.0).tan().powi(2);
            assert!(
                (n - kp / 2.0).abs() < 1e-9 * kp,
                "phi {phi}: N {n} vs Kp/2 {}",
                kp / 2.0
            );
            assert!(
                (rho - deg(45.0 - phi / 2.0)).abs() < 1e-6,
                "rho {}",
                rho.to_degrees()
            );
        }
    }

    #[test]
    fn rough_vertical_wall_matches_coulomb_passive_pressure() {
        // beta = 90 deg with wall friction delta: Coulomb's passive coefficient (plane
        // failure surface) Kp = cos^2 phi / (cos delta (1 - sqrt(sin(phi + delta) sin phi / cos delta))^2),
        // with the thrust inclined at delta: N_gamma = Kp / 2 (the thrust itself).
        let (phi, delta) = (deg(38.0), deg(22.0));
        let kp = phi.cos().powi(2)
            / (delta.cos()
                * (1.0 - ((phi + delta).sin() * phi.sin() / delta.cos()).sqrt()).powi(2));
        let (n, _) = n_gamma(deg(90.0), phi, delta);
        assert!(
            (n - kp / 2.0).abs() < 1e-6 * kp,
            "N {n} vs Coulomb Kp/2 {}",
            kp / 2.0
        );
    }

    #[test]
    fn table_interpolates_the_minimisation() {
        let (phi, delta) = (deg(38.0), deg(22.0));
        let t = CuttingTable::new(phi, delta);
        for b in [10.0, 33.3, 45.0, 71.9, 90.0, 110.0] {
            let exact = n_gamma(deg(b), phi, delta).0;
            assert!(
                (t.n_gamma(deg(b)) / exact - 1.0).abs() < 2e-3,
                "beta {b}: {} vs {exact}",
                t.n_gamma(deg(b))
            );
        }
        // Steeper blades and deeper cuts cost more; depth enters squared without surcharge.
        assert!(t.n_gamma(deg(90.0)) > t.n_gamma(deg(45.0)));
        let (h1, _) = t.force(deg(60.0), 0.1, 1.0, 19e3, 0.0);
        let (h2, _) = t.force(deg(60.0), 0.2, 1.0, 19e3, 0.0);
        assert!((h2 / h1 - 4.0).abs() < 1e-12);
        assert_eq!(t.force(deg(60.0), 0.0, 1.0, 19e3, 0.0), (0.0, 0.0));
    }
}
