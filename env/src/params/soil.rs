//! The soil surface: support, friction and the cutting law's soil properties.

use super::check::{check, require, End, Range};
use crate::error::ParamError;
use serde::{Deserialize, Serialize};

/// A soil surface: a straight line in the plane, with a spring-damper normal force and
/// Coulomb friction at the bucket tip (support) and the cutting resistance of the layer
/// the bucket cuts (Reece / McKyes, [`crate::soil`]). Default: gravel, USCS group GP.
///
/// The soil is cohesionless (GP: cohesion 0, NAVFAC DM-7.02 (1986) Table 1, typical
/// properties of compacted materials), so the cohesion and adhesion terms of the
/// earthmoving equation vanish.
///
/// Two plant states belong to the soil: the floor (how deep the soil under the tip has
/// already been cut or pressed, below the surface) and the volume of cut soil carried in
/// the bucket. The normal support acts on penetration below the floor, so a bucket that
/// moves along at a constant depth cuts its layer (resisted by the cutting law) instead of
/// compressing a spring ever deeper; the cut soil fills the bucket and its weight acts at
/// the bucket's payload point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SoilParams {
    /// Incline of the surface, rad, positive = rising away from the machine (+x).
    pub incline_rad: f64,
    /// A point of the surface in the base frame, m. Default (0, -1.95): level ground
    /// 1.95 m below the boom foot pin (estimated for a 21 t machine).
    pub point_m: [f64; 2],
    /// Normal stiffness per metre of penetration below the floor, N/m. Default 2e6
    /// (estimated for gravel, USCS GP, as seen by a 1 m wide bucket edge).
    pub stiffness_npm: f64,
    /// Normal damping while penetrating, N s/m. Default 2e4 (estimated).
    pub damping_nspm: f64,
    /// Soil-steel friction coefficient `tan delta`, 1, used by the support friction and as
    /// the soil-tool friction of the cutting law. Default 0.40 (delta = 22 deg: NAVFAC
    /// DM-7.02 (1986) Table 1 of ultimate friction factors, steel sheet piles against clean
    /// gravel and gravel-sand mixtures).
    pub friction_coefficient: f64,
    /// Tangential speed over which friction and cutting force are regularised through
    /// zero, m/s. Default 0.05 (estimated: keeps the contact friction stable at the substep;
    /// task speeds are 0.5 m/s).
    pub friction_smoothing_mps: f64,
    /// Unit weight of the soil in place, N/m^3. Default 18.9e3 (NAVFAC DM-7.02 Table 1: GP,
    /// maximum dry unit weight 115-125 lb/ft^3 = 18.1-19.6 kN/m^3; the middle).
    pub unit_weight_npm3: f64,
    /// Internal friction angle, rad. Default 37 deg (NAVFAC DM-7.02 Table 1: GP,
    /// tan phi > 0.74; the bound, which errs towards less cutting resistance).
    pub friction_angle_rad: f64,
    /// Surcharge pressure on the surface ahead of the bucket, Pa. Default 0 (a free gravel
    /// surface; the cut soil goes into the bucket and is counted there).
    pub surcharge_pa: f64,
    /// Width of the cut (bucket cutting width), m. Default 0.95 (estimated: a 0.92 m^3
    /// general-purpose bucket of this class, 0.9-1.0 m between its side cutters).
    pub cutting_width_m: f64,
    /// Length of the bucket's cutting edge and bottom wear strip behind the tip, m: the
    /// floor under the tip becomes the tip's own depth once the tip has moved this far
    /// along at that depth. Default 0.3 (estimated from the lip and wear-strip size).
    pub cut_length_m: f64,
    /// Bucket capacity, m^3 (loose, heaped). Default 0.92 (Robex 210LC-7 standard bucket);
    /// beyond it the cut soil spills.
    pub bucket_capacity_m3: f64,
    /// Swell of the cut soil: loose volume over volume in place, 1. Default 1.12
    /// (estimated: 10-15 % for gravel in earthmoving handbooks' material tables).
    pub swell_factor: f64,
}

impl Default for SoilParams {
    fn default() -> Self {
        Self {
            incline_rad: 0.0,
            point_m: [0.0, -1.95],
            stiffness_npm: 2e6,
            damping_nspm: 2e4,
            friction_coefficient: 0.40,
            friction_smoothing_mps: 0.05,
            unit_weight_npm3: 18.9e3,
            friction_angle_rad: 37f64.to_radians(),
            surcharge_pa: 0.0,
            cutting_width_m: 0.95,
            cut_length_m: 0.3,
            bucket_capacity_m3: 0.92,
            swell_factor: 1.12,
        }
    }
}

impl SoilParams {
    /// Hard ground (rock or concrete): the same line, 25 times stiffer, and not cut.
    pub fn hard() -> Self {
        Self {
            stiffness_npm: 5e7,
            damping_nspm: 2e5,
            unit_weight_npm3: 0.0,
            ..Self::default()
        }
    }
}

impl SoilParams {
    /// Checks the section; fields are named `soil.*`.
    pub(crate) fn validate(&self) -> Result<(), ParamError> {
        use std::f64::consts::FRAC_PI_2;
        check(
            "soil.incline_rad",
            self.incline_rad,
            Range::new(
                End::Open(-FRAC_PI_2),
                End::Open(FRAC_PI_2),
                "rad",
                "admissible: a surface that is not vertical",
            ),
        )?;
        check(
            "soil.point_m[0]",
            self.point_m[0],
            Range::closed(-50.0, 50.0, "m", "admissible: within 50 m of the boom foot"),
        )?;
        check(
            "soil.point_m[1]",
            self.point_m[1],
            Range::closed(-50.0, 50.0, "m", "admissible: within 50 m of the boom foot"),
        )?;
        check(
            "soil.stiffness_npm",
            self.stiffness_npm,
            Range::closed(
                1e3,
                1e10,
                "N/m",
                "admissible: 1 kN/m to 10 GN/m; admission's substep ceiling bounds the stiff end",
            ),
        )?;
        check(
            "soil.damping_nspm",
            self.damping_nspm,
            Range::up_to(1e8, "N s/m", "admissible: up to 100 MN s/m"),
        )?;
        check(
            "soil.friction_coefficient",
            self.friction_coefficient,
            Range::up_to(2.0, "1", "admissible: 0-2; steel on gravel ~0.4"),
        )?;
        check(
            "soil.friction_smoothing_mps",
            self.friction_smoothing_mps,
            Range::closed(
                1e-4,
                1.0,
                "m/s",
                "admissible: 0.1 mm/s to 1 m/s; 5 cm/s estimated",
            ),
        )?;
        check(
            "soil.unit_weight_npm3",
            self.unit_weight_npm3,
            Range::up_to(
                3e4,
                "N/m^3",
                "admissible: up to 30 kN/m^3, above rock fill (~22)",
            ),
        )?;
        check(
            "soil.friction_angle_rad",
            self.friction_angle_rad,
            Range::new(
                End::Open(0.0),
                End::Open(1.2),
                "rad",
                "admissible: 0-69 deg; gravel 35-45 deg",
            ),
        )?;
        // Both are finite here (checked above).
        require(
            self.friction_coefficient.atan() + self.friction_angle_rad <= 2.0,
            "soil.friction_coefficient",
            self.friction_coefficient,
            "atan of it plus friction_angle_rad must be below 2 rad",
        )?;
        check(
            "soil.surcharge_pa",
            self.surcharge_pa,
            Range::up_to(1e6, "Pa", "admissible: up to 10 bar"),
        )?;
        check(
            "soil.cutting_width_m",
            self.cutting_width_m,
            Range::closed(
                0.1,
                5.0,
                "m",
                "admissible: 0.1-5 m; the class's bucket 0.95 m",
            ),
        )?;
        check(
            "soil.cut_length_m",
            self.cut_length_m,
            Range::closed(0.01, 5.0, "m", "admissible: 1 cm to 5 m"),
        )?;
        check(
            "soil.bucket_capacity_m3",
            self.bucket_capacity_m3,
            Range::closed(
                0.01,
                10.0,
                "m^3",
                "admissible: 10 L to 10 m^3; the class's bucket 0.92 m^3",
            ),
        )?;
        check(
            "soil.swell_factor",
            self.swell_factor,
            Range::closed(1.0, 3.0, "1", "admissible: 1-3; gravel 1.12"),
        )
    }
}
