//! The rigid-body front: links, payload and gravity.

use super::check::{check, End, Range};
use super::constants::{GRAVITY, LINK_NAMES};
use crate::error::ParamError;
use serde::{Deserialize, Serialize};

/// One rigid link of the front.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkParams {
    /// Pin-to-pin length (for the bucket: pin to tooth tip), m.
    pub length_m: f64,
    /// Mass including pins, cylinders attached to the link and linkage, kg.
    pub mass_kg: f64,
    /// Centre of mass in the link frame (x along the link line, y to its left), m.
    pub com_m: [f64; 2],
    /// Moment of inertia about the centre of mass, kg m^2.
    pub inertia_kgm2: f64,
}

/// Mechanics of the planar front (boom, arm, bucket) and of the base it rides on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MechanicsParams {
    /// Boom. Length 5.68 m (a common 21 t front; with arm and bucket it sums to the paper's
    /// 10.06 m). Mass 1,335 kg: the paper's 2.67 t front split 50/27/23 % like typical
    /// boom/arm/bucket weights of 21 t machines (estimated). CoM 46 % along the line and
    /// 0.30 m above it, because the boom is bent upwards (estimated). Inertia
    /// m (L^2 + h^2) / 12 with section height h = 0.6 m (slender box beam, estimated).
    pub boom: LinkParams,
    /// Arm. Length 2.92 m (common 21 t front). Mass 720 kg (27 % of 2.67 t). CoM at 1.1 m,
    /// nearer the boom pin because of the cylinder bosses and the rear lever (estimated).
    /// Inertia m (L^2 + 0.4^2) / 12 (estimated).
    pub arm: LinkParams,
    /// Bucket, pin to tooth tip. Length 1.46 m (10.06 - 5.68 - 2.92). Mass 615 kg (23 % of
    /// 2.67 t; a 0.92 m^3 bucket of the Robex 210LC-7 weighs 600-700 kg). CoM 0.70 m along,
    /// 0.30 m to the side of the bowl (estimated). Inertia m (L^2 + 0.8^2) / 12 (estimated).
    pub bucket: LinkParams,
    /// Payload carried in the bucket, kg. Default 0. Randomised by the payload range.
    pub payload_kg: f64,
    /// Payload centre of mass in the bucket frame, m. Default (0.8, 0.35): inside the bowl
    /// (estimated from the bucket shape).
    pub payload_com_m: [f64; 2],
    /// Gravitational acceleration, m/s^2. Default standard gravity.
    pub gravity_mps2: f64,
    /// The base (upper structure and undercarriage) and its track-ground contact; used
    /// while `switches.base_pitch` is on.
    pub base: BaseParams,
}

/// The machine's base: the upper structure and the undercarriage as one rigid body that
/// heaves and pitches on the track-ground contact at its two tumblers (the front idler
/// and the sprocket), in the base frame of [`crate::params`] (origin at the boom foot
/// pin). The class machine is the Hyundai Robex 210LC-7 (Hyundai, R210LC-7 service
/// manual, section 1 group 2 "Specifications": operating weight 21,700 kg, distance
/// between tumblers 3,650 mm, undercarriage length 4,440 mm, 600 mm shoes, ground
/// pressure 0.46 kgf/cm^2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BaseParams {
    /// Upper structure (house, counterweight, engine, cab, pumps, tanks), kg. Default
    /// 9,400: the HX220L (successor of the R210LC-7, same 5.68 m mono boom) weight table
    /// lists the upperstructure assembly at 10,900 kg with the long-reach 5,300 kg
    /// counterweight (Hyundai, HX220L service manual, section 1, weights of the long-reach
    /// version); with the standard machine's 3,800 kg counterweight (its lifting-capacity
    /// table) it is 10,900 - 5,300 + 3,800 = 9,400 kg.
    pub upper_mass_kg: f64,
    /// Upper structure's centre of mass, m. Default (-1.10, -0.35): 0.95 m behind the
    /// swing centre (estimated: the 3,800 kg counterweight's centroid 2.4 m behind it,
    /// inside the 2.83 m rear-end swing radius, and the other 5,600 kg 0.3 m behind it)
    /// and 1.60 m above the ground (estimated: between the counterweight's 1.06 m ground
    /// clearance and the 2.32 m engine cover height of the spec sheet).
    pub upper_com_m: [f64; 2],
    /// Upper structure's moment of inertia about its centre of mass (pitch), kg m^2.
    /// Default 1.6e4 (estimated: the counterweight as a 0.6 m x 1.2 m block 1.45 m behind
    /// the centre of mass, the rest as a 3.0 m x 1.3 m block 0.65 m ahead of it).
    pub upper_inertia_kgm2: f64,
    /// Undercarriage (track frames, tracks, rollers, idlers, travel motors, swing
    /// bearing), kg. Default 9,630: the rest of the 21,700 kg operating weight after the
    /// upper structure and the model's 2,670 kg front.
    pub undercarriage_mass_kg: f64,
    /// Undercarriage's centre of mass, m. Default (-0.15, -1.50): under the swing centre
    /// (the track frame is symmetric about it) and 0.45 m above the ground (estimated: half
    /// the track height of about 0.9 m).
    pub undercarriage_com_m: [f64; 2],
    /// Undercarriage's moment of inertia about its centre of mass (pitch), kg m^2. Default
    /// m (L^2 + H^2) / 12 with the undercarriage length L = 4.44 m (spec sheet) and a
    /// height H = 0.9 m (estimated): 16,470 kg m^2.
    pub undercarriage_inertia_kgm2: f64,
    /// Horizontal position of the front tumbler's (idler's) ground contact, m. Default
    /// 1.675: half the 3.65 m between tumblers (spec sheet) ahead of the swing centre,
    /// which is 0.15 m behind the boom foot pin (estimated from side-view drawings of
    /// the class: the foot pin sits 0.1-0.2 m ahead of the swing centre).
    pub front_tumbler_x_m: f64,
    /// Horizontal position of the rear tumbler's (sprocket's) ground contact, m. Default
    /// -1.975 (3.65 m behind the front one).
    pub rear_tumbler_x_m: f64,
    /// Height of the ground under the tracks, m. Default -1.95 (the default soil surface,
    /// estimated for a 21 t machine).
    pub track_ground_y_m: f64,
    /// Normal stiffness of the track-ground contact at each tumbler, N/m. Default 1.51e8:
    /// half the tracks' vertical stiffness `k_s A`, with the modulus of subgrade reaction
    /// k_s = 64 MN/m^3 (Bowles 1996, "Foundation Analysis and Design", 5th ed., Table 9-1:
    /// dense sand 64-128 MN/m^3; its lower end for compacted gravel) over the contact area
    /// A = 21,700 kg / 0.46 kgf/cm^2 = 4.72 m^2 of the spec sheet's ground pressure.
    /// The two tumbler springs carry the tracks' vertical stiffness; their pitch
    /// stiffness is that of two points 3.65 m apart (the tracks' distributed contact is
    /// softer in pitch; estimated: the tipping limit does not depend on it).
    pub track_stiffness_npm: f64,
    /// Normal damping of the track-ground contact at each tumbler, N s/m. Default 5e5
    /// (estimated: a damping ratio of about 0.2 of the machine's heave mode on the two
    /// springs, `2 zeta sqrt(2 k m) / 2`, in the range of soil radiation damping of
    /// footings).
    pub track_damping_nspm: f64,
}

impl Default for BaseParams {
    fn default() -> Self {
        let l = 4.44f64;
        let h = 0.9f64;
        Self {
            upper_mass_kg: 9400.0,
            upper_com_m: [-1.10, -0.35],
            upper_inertia_kgm2: 1.6e4,
            undercarriage_mass_kg: 9630.0,
            undercarriage_com_m: [-0.15, -1.50],
            undercarriage_inertia_kgm2: 9630.0 * (l * l + h * h) / 12.0,
            front_tumbler_x_m: 1.675,
            rear_tumbler_x_m: -1.975,
            track_ground_y_m: -1.95,
            track_stiffness_npm: 1.51e8,
            track_damping_nspm: 5e5,
        }
    }
}

impl BaseParams {
    /// Checks the section; fields are named `mechanics.base.*`.
    pub(crate) fn validate(&self) -> Result<(), ParamError> {
        let f = |s: &str| format!("mechanics.base.{s}");
        check(&f("upper_mass_kg"), self.upper_mass_kg, BASE_MASS)?;
        check(&f("upper_com_m[0]"), self.upper_com_m[0], BASE_POSITION)?;
        check(&f("upper_com_m[1]"), self.upper_com_m[1], BASE_POSITION)?;
        check(
            &f("upper_inertia_kgm2"),
            self.upper_inertia_kgm2,
            BASE_INERTIA,
        )?;
        check(
            &f("undercarriage_mass_kg"),
            self.undercarriage_mass_kg,
            BASE_MASS,
        )?;
        check(
            &f("undercarriage_com_m[0]"),
            self.undercarriage_com_m[0],
            BASE_POSITION,
        )?;
        check(
            &f("undercarriage_com_m[1]"),
            self.undercarriage_com_m[1],
            BASE_POSITION,
        )?;
        check(
            &f("undercarriage_inertia_kgm2"),
            self.undercarriage_inertia_kgm2,
            BASE_INERTIA,
        )?;
        check(
            &f("front_tumbler_x_m"),
            self.front_tumbler_x_m,
            BASE_POSITION,
        )?;
        check(&f("rear_tumbler_x_m"), self.rear_tumbler_x_m, BASE_POSITION)?;
        // The coupling as a range whose end is the other field's value, so that it is
        // declared (`check::declared`) with the front tumbler's position of the plant.
        check(
            &f("rear_tumbler_x_m"),
            self.rear_tumbler_x_m,
            Range::new(
                End::Unbounded,
                End::Closed(self.front_tumbler_x_m - 0.5),
                "m",
                "must lie at least 0.5 m behind front_tumbler_x_m (admissible: the class has 3.65 m between tumblers)",
            ),
        )?;
        check(&f("track_ground_y_m"), self.track_ground_y_m, BASE_POSITION)?;
        check(
            &f("track_stiffness_npm"),
            self.track_stiffness_npm,
            TRACK_STIFFNESS,
        )?;
        check(
            &f("track_damping_nspm"),
            self.track_damping_nspm,
            TRACK_DAMPING,
        )
    }
}

impl Default for MechanicsParams {
    fn default() -> Self {
        let rod_i = |m: f64, l: f64, h: f64| m * (l * l + h * h) / 12.0;
        Self {
            boom: LinkParams {
                length_m: 5.68,
                mass_kg: 1335.0,
                com_m: [2.61, 0.30],
                inertia_kgm2: rod_i(1335.0, 5.68, 0.6),
            },
            arm: LinkParams {
                length_m: 2.92,
                mass_kg: 720.0,
                com_m: [1.10, 0.10],
                inertia_kgm2: rod_i(720.0, 2.92, 0.4),
            },
            bucket: LinkParams {
                length_m: 1.46,
                mass_kg: 615.0,
                com_m: [0.70, 0.30],
                inertia_kgm2: rod_i(615.0, 1.46, 0.8),
            },
            payload_kg: 0.0,
            payload_com_m: [0.8, 0.35],
            gravity_mps2: GRAVITY,
            base: BaseParams::default(),
        }
    }
}

impl MechanicsParams {
    /// The three links in array order.
    pub fn links(&self) -> [&LinkParams; 3] {
        [&self.boom, &self.arm, &self.bucket]
    }
}

impl MechanicsParams {
    /// Checks the section; fields are named `mechanics.*`.
    pub(crate) fn validate(&self) -> Result<(), ParamError> {
        for (name, link) in LINK_NAMES.iter().zip(self.links()) {
            let f = |s: &str| format!("mechanics.{name}.{s}");
            check(&f("length_m"), link.length_m, LENGTH)?;
            check(&f("mass_kg"), link.mass_kg, MASS)?;
            check(&f("inertia_kgm2"), link.inertia_kgm2, INERTIA)?;
            check(&f("com_m[0]"), link.com_m[0], COM)?;
            check(&f("com_m[1]"), link.com_m[1], COM)?;
        }
        check("mechanics.payload_kg", self.payload_kg, PAYLOAD)?;
        check("mechanics.payload_com_m[0]", self.payload_com_m[0], COM)?;
        check("mechanics.payload_com_m[1]", self.payload_com_m[1], COM)?;
        check("mechanics.gravity_mps2", self.gravity_mps2, GRAVITY_RANGE)?;
        self.base.validate()
    }
}

/// Link length: 0.1-20 m (admissible: a 21 t front's links are 1.5-6 m; from a tenth of a
/// metre to a 20 m long-reach boom).
const LENGTH: Range = Range::closed(
    0.1,
    20.0,
    "m",
    "admissible: 0.1 to 20 m, around a 21 t front's 1.5-6 m links",
);
/// Link mass: (0, 20,000] kg.
const MASS: Range = Range::new(
    End::Closed(1.0),
    End::Closed(2e4),
    "kg",
    "admissible: 1 kg to 20 t, around the 21 t class's 600-1,400 kg links",
);
/// Link inertia about its centre of mass: (0, 1e6] kg m^2.
const INERTIA: Range = Range::new(
    End::Closed(1e-3),
    End::Closed(1e6),
    "kg m^2",
    "admissible: 20 t on a 20 m link, m L^2 / 12 < 1e6",
);
/// A centre of mass in its link's frame: within 20 m.
const COM: Range = Range::closed(
    -20.0,
    20.0,
    "m",
    "admissible: within the longest admissible link",
);
/// Payload in the bucket: [0, 10,000] kg.
const PAYLOAD: Range = Range::up_to(
    5000.0,
    "kg",
    "admissible: a 0.92 m^3 bucket of 2 t/m^3 soil holds about 1.9 t; 5 t bounds it with room",
);
/// Gravity: [0, 100] m/s^2.
const GRAVITY_RANGE: Range = Range::up_to(
    100.0,
    "m/s^2",
    "admissible: from none to about 10 g; standard gravity 9.80665",
);
/// Mass of a part of the base: [100, 100,000] kg.
const BASE_MASS: Range = Range::closed(
    100.0,
    1e5,
    "kg",
    "admissible: 100 kg to 100 t, around the 21 t class's 9-10 t upper structure and undercarriage",
);
/// Pitch inertia of a part of the base about its centre of mass: [1, 1e7] kg m^2.
const BASE_INERTIA: Range = Range::closed(
    1.0,
    1e7,
    "kg m^2",
    "admissible: 100 t on a 20 m body, m L^2 / 12 < 1e7",
);
/// Track-ground stiffness at a tumbler: [1e6, 1e10] N/m.
const TRACK_STIFFNESS: Range = Range::new(
    End::Closed(1e6),
    End::Closed(1e10),
    "N/m",
    "admissible: from soft mud (0.2 m of sinkage under the machine) to rock; Bowles 1996 Table 9-1 spans 4.8-128 MN/m^3 of subgrade modulus, 1e7-3e8 N/m at a tumbler",
);
/// Track-ground damping at a tumbler: [0, 1e8] N s/m.
const TRACK_DAMPING: Range = Range::up_to(1e8, "N s/m", "admissible: none to 200x the default 5e5");
/// A position on the base (centre of mass, tumbler contact, ground): within 20 m.
const BASE_POSITION: Range = Range::closed(
    -20.0,
    20.0,
    "m",
    "admissible: within 20 m of the boom foot pin, around the class's 2.8 m tail and 1.95 m foot height",
);
