//! What a step returns, declared once.
//!
//! [`StepReply`] and [`STEP_REPLY_FIELDS`] come from one declaration below: each field's
//! name, Rust type (hence its wire type), length, unit and meaning (its doc comment). The
//! table is what the generated artefacts are written from: `protocol/WIRE.md`'s table of
//! the step reply's fields and the Python client's schema module
//! (`python_client/excavator_gym/transport/step_reply_schema.py`), both regenerated and
//! checked by `protocol/tests/schema.rs` (`UPDATE_GOLDEN=1` rewrites them). A field added
//! here is a field of the struct, of the table, of WIRE.md and of the Python codec; the
//! server fills it in its one mapping from an episode's step (`server/src/reply.rs`,
//! `step_reply`).

use serde::{Deserialize, Serialize};

use crate::MAX_TEXT_BYTES;

/// How a field of a [`StepReply`] is encoded (WIRE.md, "Primitive encodings").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WireType {
    /// `f64`.
    F64,
    /// `bool`.
    Bool,
    /// `String`.
    Text,
    /// `Vec<f64>`.
    F64s,
}

impl WireType {
    /// The type as WIRE.md names it.
    pub const fn rust_name(self) -> &'static str {
        match self {
            WireType::F64 => "f64",
            WireType::Bool => "bool",
            WireType::Text => "String",
            WireType::F64s => "Vec<f64>",
        }
    }
}

/// How many elements a field of a [`StepReply`] has.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Length {
    /// One value (an `f64` or a `bool`).
    One,
    /// Exactly this many elements.
    Fixed(usize),
    /// As many as the spec's observation layout has fields (`Spec.observation`).
    Observation,
    /// None, or as many as the spec's surface layout has fields (`Spec.surface_ahead`):
    /// present when the scenario's `observation.surface_ahead` is on.
    SurfaceAhead,
    /// A text of at most this many bytes of UTF-8.
    AtMostBytes(usize),
}

impl Length {
    /// Whether `n` elements (bytes of a text) fit, with `observation` and `surface_ahead`
    /// the lengths of the spec's layouts.
    pub fn admits(self, n: usize, observation: usize, surface_ahead: usize) -> bool {
        match self {
            Length::One => n == 1,
            Length::Fixed(k) => n == k,
            Length::Observation => n == observation,
            Length::SurfaceAhead => n == 0 || n == surface_ahead,
            Length::AtMostBytes(k) => n <= k,
        }
    }

    /// The most elements (bytes of a text) the field can have.
    pub fn most(self, observation: usize, surface_ahead: usize) -> usize {
        match self {
            Length::One => 1,
            Length::Fixed(k) | Length::AtMostBytes(k) => k,
            Length::Observation => observation,
            Length::SurfaceAhead => surface_ahead,
        }
    }
}

/// One field of a [`StepReply`], in wire order ([`STEP_REPLY_FIELDS`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReplyField {
    /// The field's name (in Rust, in JSON, in the Python client's dicts).
    pub name: &'static str,
    /// Its encoding.
    pub wire: WireType,
    /// How many elements it has.
    pub length: Length,
    /// Unit (`1` for a ratio, empty for a flag or a text).
    pub unit: &'static str,
    /// What it is (the field's doc comment).
    pub meaning: &'static str,
}

/// The Rust types a step reply's fields may have: their encoding, element count, and the
/// longest value of a length.
trait WireValue: Sized {
    const WIRE: WireType;
    fn count(&self) -> usize;
    fn longest(length: Length, observation: usize, surface_ahead: usize) -> Self;
}

impl WireValue for f64 {
    const WIRE: WireType = WireType::F64;
    fn count(&self) -> usize {
        1
    }
    fn longest(_: Length, _: usize, _: usize) -> Self {
        0.0
    }
}

impl WireValue for bool {
    const WIRE: WireType = WireType::Bool;
    fn count(&self) -> usize {
        1
    }
    fn longest(_: Length, _: usize, _: usize) -> Self {
        false
    }
}

impl WireValue for String {
    const WIRE: WireType = WireType::Text;
    fn count(&self) -> usize {
        self.len()
    }
    fn longest(length: Length, observation: usize, surface_ahead: usize) -> Self {
        "t".repeat(length.most(observation, surface_ahead))
    }
}

impl WireValue for Vec<f64> {
    const WIRE: WireType = WireType::F64s;
    fn count(&self) -> usize {
        self.len()
    }
    fn longest(length: Length, observation: usize, surface_ahead: usize) -> Self {
        vec![0.0; length.most(observation, surface_ahead)]
    }
}

macro_rules! step_reply {
    (
        $(#[$meta:meta])*
        pub struct $name:ident {
            $(
                $(#[doc = $doc:literal])+
                $field:ident: $ty:ty, $length:expr, $unit:literal;
            )+
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
        pub struct $name {
            $($(#[doc = $doc])+ pub $field: $ty,)+
        }

        /// The fields of a [`StepReply`] in wire order, from the same declaration as the
        /// struct.
        pub const STEP_REPLY_FIELDS: &[ReplyField] = &[$(ReplyField {
            name: stringify!($field),
            wire: <$ty as WireValue>::WIRE,
            length: $length,
            unit: $unit,
            meaning: concat!($($doc),+),
        },)+];

        impl $name {
            /// The reply whose encoding is the longest one: every vector and text at the
            /// most its [`Length`] allows, with `observation` and `surface_ahead` the
            /// lengths of the spec's layouts (the server bounds a batch's reply with it).
            pub fn longest(observation: usize, surface_ahead: usize) -> Self {
                Self {
                    $($field: WireValue::longest($length, observation, surface_ahead),)+
                }
            }

            /// Each field's name and element count (bytes of a text), in wire order.
            pub fn counts(&self) -> Vec<(&'static str, usize)> {
                vec![$((stringify!($field), WireValue::count(&self.$field)),)+]
            }
        }
    };
}

step_reply! {
    /// Result of a step. Its fields, their wire types, lengths, units and meanings are
    /// listed in [`STEP_REPLY_FIELDS`] (and WIRE.md's table, generated from it).
    pub struct StepReply {
        /// Observation after the step, laid out as `Spec.observation`.
        obs: Vec<f64>, Length::Observation, "see `Spec.observation`";
        /// Reward of the step, in [0, 1].
        reward: f64, Length::One, "1";
        /// The episode ended by failure.
        terminated: bool, Length::One, "";
        /// The episode ended by time.
        truncated: bool, Length::One, "";
        /// Episode time after the step.
        time_s: f64, Length::One, "s";
        /// True tip height above the task line.
        vertical_error_m: f64, Length::One, "m";
        /// Why the episode terminated; empty if it did not.
        termination: String, Length::AtMostBytes(MAX_TEXT_BYTES), "";
        /// Reference minus true joint angles (boom, arm, bucket).
        joint_error_rad: Vec<f64>, Length::Fixed(3), "rad";
        /// Valve commands applied in this step (boom, arm, bucket; in residual mode
        /// TDCSA-ISS's command with the residual acting on it).
        command: Vec<f64>, Length::Fixed(3), "1";
        /// Arm pin, bucket pin and tooth tip after the step, as x, y pairs.
        pins_m: Vec<f64>, Length::Fixed(6), "m";
        /// The reward's costs: vertical, joint, command rate (each in [0, its weight]);
        /// `reward = 1 - sum`.
        reward_terms: Vec<f64>, Length::Fixed(3), "1";
        /// The soil's force on the bucket along the surface after the step (support, its
        /// friction, cutting, the pile's drag), magnitude; 0 in free space.
        soil_tangential_force_n: f64, Length::One, "N";
        /// The same force normal to the surface, magnitude; 0 in free space.
        soil_normal_force_n: f64, Length::One, "N";
        /// Depth of the tip below the ground (0 above it); 0 in free space.
        soil_penetration_m: f64, Length::One, "m";
        /// Soil cut so far in the episode, in place; 0 in free space.
        soil_cut_m3: f64, Length::One, "m^3";
        /// Soil in the bucket, in place; 0 in free space.
        soil_carried_m3: f64, Length::One, "m^3";
        /// Soil in the pile ahead of the edge, in place; 0 in free space.
        soil_pile_m3: f64, Length::One, "m^3";
        /// Soil spilt so far, in place; 0 in free space.
        soil_spilt_m3: f64, Length::One, "m^3";
        /// The machine base's pitch after the step, nose up; 0 with the base fixed.
        base_pitch_deg: f64, Length::One, "deg";
        /// The optional surface observation after the step, laid out as
        /// `Spec.surface_ahead`; empty unless the scenario's `observation.surface_ahead`
        /// is on.
        surface_ahead: Vec<f64>, Length::SurfaceAhead, "see `Spec.surface_ahead`";
    }
}

impl StepReply {
    /// The first field whose element count its [`Length`] does not admit, with
    /// `observation` and `surface_ahead` the lengths of the spec's layouts, as
    /// `(name, count)`; `None` when every field fits.
    pub fn misfit(
        &self,
        observation: usize,
        surface_ahead: usize,
    ) -> Option<(&'static str, usize)> {
        self.counts()
            .into_iter()
            .zip(STEP_REPLY_FIELDS)
            .find(|((_, n), f)| !f.length.admits(*n, observation, surface_ahead))
            .map(|(c, _)| c)
    }
}
