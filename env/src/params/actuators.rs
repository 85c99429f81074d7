//! The actuators of the three links: their cylinders, mounting, pin friction and end
//! stops.

use super::check::{check, Range};
use super::constants::LINK_NAMES;
use super::cylinders::CylinderParams;
use super::linkage::LinkageParams;
use crate::error::ParamError;
use serde::{Deserialize, Serialize};

/// Cylinders of the three links, their mounting and their end stops.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActuatorParams {
    /// Boom: two cylinders, bore 120 mm, rod 85 mm, stroke 1,260 mm (CAT 320 / 320C spec
    /// sheet). Retracted length 1.85 m (estimated: stroke + 0.59 m for eyes, piston and
    /// gland). Dead volumes: 2 x 0.25 L in the cylinders plus 2.1 L of hose (head) and
    /// 2 x 0.25 L + 1.8 L (rod) (estimated: ~4 m of 1" hose). Seal friction, both cylinders
    /// together: 4 kN Coulomb, 6 kN breakaway, Stribeck velocity 10 mm/s, viscous
    /// 20 kN s/m (estimated: breakaway ~2.7 bar over the head area, ~1 % of the 770 kN
    /// stall force, the order of the minimum-pressure figures of cylinder makers' no-load
    /// tests; viscous 10 kN s/m per cylinder, seal friction only). No lumped damping: pin
    /// friction ([`ActuatorParams::pin_friction_coefficient`]) and the line losses of the
    /// circuit are modelled as such.
    pub boom: CylinderParams,
    /// Arm (stick): bore 140 mm, rod 100 mm (estimated for the 140 mm bore), stroke
    /// 1,504 mm (CAT 320). Retracted length 2.11 m (estimated). Dead volumes 0.4 L + 2.2 L
    /// hose (head), 0.4 L + 2.0 L (rod) (estimated: ~5 m of 1" hose along the boom).
    /// Seal friction 3 kN / 4.5 kN / 10 mm/s / 15 kN s/m (estimated as for the boom:
    /// breakaway ~2.9 bar over the head area).
    pub arm: CylinderParams,
    /// Bucket: bore 120 mm, rod 80 mm (estimated), stroke 1,104 mm (CAT 320). Retracted
    /// length 1.87 m (estimated). Dead volumes 0.25 L + 1.9 L (head), 0.25 L + 1.7 L
    /// (rod) (estimated: ~8 m of 3/4" hose along boom and arm). Seal friction 2 kN / 3 kN /
    /// 10 mm/s / 10 kN s/m (estimated as for the boom: breakaway ~2.7 bar).
    pub bucket: CylinderParams,
    /// Mounting geometry.
    pub linkage: LinkageParams,
    /// Coulomb friction coefficient of the pins (hardened steel pins in steel bushings,
    /// greased, boundary lubrication), 1. Default 0.12 (estimated from the 0.08-0.15 range
    /// of boundary-lubricated plain bearings). Pin friction is Coulomb friction: torque
    /// `mu r |F|` at each pin carrying the cylinder force `F`, as a piston force
    /// `mu r n |F| / (dl/dq)` with `n` the pins' rotation per joint rotation. It takes part
    /// in the stick state: breakaway = seal breakaway + pin friction.
    pub pin_friction_coefficient: f64,
    /// Pin radius per link (boom, arm, bucket), m. Default 0.045, 0.045, 0.04 (estimated:
    /// 80-100 mm pins of 20-22 t fronts).
    pub pin_radius_m: [f64; 3],
    /// Rotation of the loaded pins per unit joint rotation, per link, 1. Default 2, 2, 3
    /// (estimated: the joint pin turns with the joint and the two cylinder eyes together
    /// turn about as much again; the bucket's four-bar adds the side-link and H-link pins).
    /// The pins are taken to carry the cylinder force (the link weights are small next to
    /// it at the pins that move).
    pub pin_rotation_per_joint: [f64; 3],
    /// End-of-stroke stop stiffness (cushion and mechanical stop), N/m. Default 2e8
    /// (estimated: 2 mm of penetration at the 400 kN stall force of one 120 mm cylinder,
    /// and a stop frequency below 250 rad/s so the substep resolves it).
    pub end_stop_stiffness_npm: f64,
    /// End stop damping while penetrating, N s/m. Default 1e6 (estimated: damping ratio
    /// ~0.3-1 for the 5-100 t effective masses seen at the pistons).
    pub end_stop_damping_nspm: f64,
}

impl Default for ActuatorParams {
    fn default() -> Self {
        Self {
            boom: CylinderParams {
                count: 2,
                bore_m: 0.120,
                rod_m: 0.085,
                stroke_m: 1.260,
                retracted_length_m: 1.83,
                head_dead_volume_m3: 2.6e-3,
                rod_dead_volume_m3: 2.3e-3,
                coulomb_friction_n: 4000.0,
                static_friction_n: 6000.0,
                stribeck_velocity_mps: 0.01,
                viscous_friction_nspm: 2.0e4,
            },
            arm: CylinderParams {
                count: 1,
                bore_m: 0.140,
                rod_m: 0.100,
                stroke_m: 1.504,
                retracted_length_m: 2.29,
                head_dead_volume_m3: 2.6e-3,
                rod_dead_volume_m3: 2.4e-3,
                coulomb_friction_n: 3000.0,
                static_friction_n: 4500.0,
                stribeck_velocity_mps: 0.01,
                viscous_friction_nspm: 1.5e4,
            },
            bucket: CylinderParams {
                count: 1,
                bore_m: 0.120,
                rod_m: 0.080,
                stroke_m: 1.104,
                retracted_length_m: 1.895,
                head_dead_volume_m3: 2.15e-3,
                rod_dead_volume_m3: 1.95e-3,
                coulomb_friction_n: 2000.0,
                static_friction_n: 3000.0,
                stribeck_velocity_mps: 0.01,
                viscous_friction_nspm: 1.0e4,
            },
            linkage: LinkageParams::default(),
            pin_friction_coefficient: 0.12,
            pin_radius_m: [0.045, 0.045, 0.04],
            pin_rotation_per_joint: [2.0, 2.0, 3.0],
            end_stop_stiffness_npm: 2e8,
            end_stop_damping_nspm: 1e6,
        }
    }
}

impl ActuatorParams {
    /// The three cylinders in array order.
    pub fn cylinders(&self) -> [&CylinderParams; 3] {
        [&self.boom, &self.arm, &self.bucket]
    }
}

impl ActuatorParams {
    /// Checks the section; fields are named `actuators.*`.
    pub(crate) fn validate(&self) -> Result<(), ParamError> {
        for (name, c) in LINK_NAMES.iter().zip(self.cylinders()) {
            c.validate(&format!("actuators.{name}"))?;
        }
        self.linkage.validate()?;
        check(
            "actuators.pin_friction_coefficient",
            self.pin_friction_coefficient,
            Range::up_to(1.0, "1", "admissible: 0-1; greased steel pins 0.08-0.15"),
        )?;
        for i in 0..3 {
            check(
                &format!("actuators.pin_radius_m[{i}]"),
                self.pin_radius_m[i],
                Range::up_to(0.5, "m", "admissible: up to 0.5 m; the class has 40-50 mm"),
            )?;
            check(
                &format!("actuators.pin_rotation_per_joint[{i}]"),
                self.pin_rotation_per_joint[i],
                Range::up_to(
                    10.0,
                    "1",
                    "admissible: up to 10 pins' turns per joint turn; 2-3 estimated",
                ),
            )?;
        }
        check(
            "actuators.end_stop_stiffness_npm",
            self.end_stop_stiffness_npm,
            Range::closed(
                1e5,
                1e10,
                "N/m",
                "admissible: 0.1 MN/m to 10 GN/m; admission's substep ceiling bounds the stiff end",
            ),
        )?;
        check(
            "actuators.end_stop_damping_nspm",
            self.end_stop_damping_nspm,
            Range::up_to(
                1e8,
                "N s/m",
                "admissible: up to 100 MN s/m; 1 MN s/m estimated",
            ),
        )
    }
}
