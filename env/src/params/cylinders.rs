//! One hydraulic cylinder: bore, rod, stroke, dead volumes and seal friction.

use super::check::{check, End, Range};
use crate::error::ParamError;
use serde::{Deserialize, Serialize};

/// Bore, rod and stroke of one hydraulic cylinder, and how many act in parallel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CylinderParams {
    /// Number of identical cylinders in parallel (2 for the boom), 1.
    pub count: u32,
    /// Bore diameter, m.
    pub bore_m: f64,
    /// Rod diameter, m.
    pub rod_m: f64,
    /// Stroke, m.
    pub stroke_m: f64,
    /// Pin-to-pin length when fully retracted, m.
    pub retracted_length_m: f64,
    /// Dead volume of the head (cap) side at full retraction plus its hose to the valve,
    /// for all cylinders of the link together, m^3.
    pub head_dead_volume_m3: f64,
    /// Dead volume of the rod side at full extension plus its hose, all cylinders, m^3.
    pub rod_dead_volume_m3: f64,
    /// Coulomb (sliding) seal friction, N, all cylinders together.
    pub coulomb_friction_n: f64,
    /// Static (breakaway) seal friction, N, all cylinders together (>= Coulomb).
    pub static_friction_n: f64,
    /// Stribeck velocity: the breakaway peak decays over this speed, m/s.
    pub stribeck_velocity_mps: f64,
    /// Viscous friction coefficient, N s/m.
    pub viscous_friction_nspm: f64,
}

impl CylinderParams {
    /// Head-side (cap) piston area of all cylinders together, m^2.
    pub fn head_area(&self) -> f64 {
        self.count as f64 * std::f64::consts::PI * 0.25 * self.bore_m * self.bore_m
    }
    /// Rod-side (annulus) area of all cylinders together, m^2.
    pub fn rod_area(&self) -> f64 {
        self.count as f64
            * std::f64::consts::PI
            * 0.25
            * (self.bore_m * self.bore_m - self.rod_m * self.rod_m)
    }
}

impl CylinderParams {
    /// Checks one cylinder; `prefix` names it (`actuators.boom`).
    pub(crate) fn validate(&self, prefix: &str) -> Result<(), ParamError> {
        let f = |s: &str| format!("{prefix}.{s}");
        check(
            &f("count"),
            self.count as f64,
            Range::closed(
                1.0,
                4.0,
                "1",
                "admissible: 1-4 cylinders per link; the boom has 2",
            ),
        )?;
        check(
            &f("bore_m"),
            self.bore_m,
            Range::closed(
                0.02,
                0.5,
                "m",
                "admissible: 20-500 mm bores; the class has 120-140 mm (CAT 320)",
            ),
        )?;
        check(
            &f("rod_m"),
            self.rod_m,
            Range::closed(
                0.01,
                0.45,
                "m",
                "admissible: 10-450 mm rods; the class has 80-100 mm",
            ),
        )?;
        check(
            &f("rod_m"),
            self.rod_m,
            Range::new(
                End::Unbounded,
                End::Open(self.bore_m),
                "m",
                "must be smaller than the bore (zero annulus area)",
            ),
        )?;
        check(
            &f("stroke_m"),
            self.stroke_m,
            Range::closed(
                0.1,
                5.0,
                "m",
                "admissible: 0.1-5 m; the class has 1.1-1.5 m (CAT 320)",
            ),
        )?;
        check(
            &f("retracted_length_m"),
            self.retracted_length_m,
            Range::closed(
                0.2,
                10.0,
                "m",
                "admissible: 0.2-10 m; the class has 1.85-2.11 m",
            ),
        )?;
        check(
            &f("head_dead_volume_m3"),
            self.head_dead_volume_m3,
            Range::closed(
                1e-5,
                0.05,
                "m^3",
                "admissible: 10 mL to 50 L; the class has 2-3 L of cylinder and hose",
            ),
        )?;
        check(
            &f("rod_dead_volume_m3"),
            self.rod_dead_volume_m3,
            Range::closed(
                1e-5,
                0.05,
                "m^3",
                "admissible: 10 mL to 50 L; the class has 2-3 L of cylinder and hose",
            ),
        )?;
        let friction = Range::up_to(
            1e6,
            "N",
            "admissible: up to 1 MN, above the boom's 770 kN stall force",
        );
        check(&f("coulomb_friction_n"), self.coulomb_friction_n, friction)?;
        check(&f("static_friction_n"), self.static_friction_n, friction)?;
        check(
            &f("static_friction_n"),
            self.static_friction_n,
            Range::new(
                End::Closed(self.coulomb_friction_n),
                End::Unbounded,
                "N",
                "must be >= coulomb_friction_n",
            ),
        )?;
        check(
            &f("stribeck_velocity_mps"),
            self.stribeck_velocity_mps,
            Range::closed(
                1e-4,
                1.0,
                "m/s",
                "admissible: 0.1 mm/s to 1 m/s; 10 mm/s estimated for the class",
            ),
        )?;
        check(
            &f("viscous_friction_nspm"),
            self.viscous_friction_nspm,
            Range::up_to(
                1e7,
                "N s/m",
                "admissible: up to 10 MN s/m; the class has 10-20 kN s/m",
            ),
        )
    }
}
