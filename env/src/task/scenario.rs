//! Scenarios: everything that defines an episode of the scraping task, as serde data.

use super::document::{culprit, merge};
use super::reference::LineSpec;
pub use super::reward::{RewardKind, RewardWeights};
use crate::error::ParamError;
use crate::params::check::{check, declare, End, Range};
use crate::params::{PlantParams, SoilParams, ANGLE_NOISE, PRESSURE_NOISE};
use crate::randomize::Randomization;
use serde::{Deserialize, Serialize};

/// Contact mode of an episode.
// A scenario holds one contact: the soil's size (a few hundred bytes) is immaterial.
//
// `FreeSpace {}` is a struct variant of no fields, not a unit variant: serde's
// `deny_unknown_fields` does nothing on the unit variant of an internally tagged enum
// (`{"mode": "free_space", "zz": 1}` would read).
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "mode", rename_all = "snake_case", deny_unknown_fields)]
pub enum Contact {
    /// No soil: the tip moves in free space (the paper's free-space experiments).
    FreeSpace {},
    /// The task surface is soil that the bucket scrapes along (the paper's gravel runs).
    Scraping {
        /// Soil properties; `incline_rad` and `point_m` are replaced by the task line's.
        #[serde(default)]
        soil: SoilParams,
        /// Height of the soil surface above the task line (along its normal), m. 0: the
        /// line lies on the surface; positive: the bucket cuts below the surface.
        #[serde(default)]
        depth_m: f64,
        /// The ground at the start as a height profile: breakpoints `[s, h]`, `s` along
        /// the surface from the soil's point (the task line's start, m, as
        /// `soil.initial_trench_m`'s ends), `h` the ground's height above the surface line
        /// (m, along its normal), piecewise linear between them and level at the end
        /// heights before the first and after the last (within the terrain's extent;
        /// beyond it the undisturbed line). Sorted by `s`; two points at the same `s` are
        /// a step (the later one's height holds from there on). At most
        /// [`crate::params::MAX_PROFILE_POINTS`]; heights in
        /// [`crate::params::TERRAIN_HEIGHT`] (checked by
        /// [`crate::terrain::validate_profile`], errors naming `contact.profile_m[i][j]`).
        /// `soil.initial_trench_m` is cut into it: over the trench's extent the ground is
        /// lowered to the trench's floor (`-depth`, below the surface line) where the
        /// profile is above it, as a pass at that depth cuts. Default empty: the level
        /// surface line.
        #[serde(default)]
        profile_m: Vec<[f64; 2]>,
    },
}

/// Optional parts of the observation, appended after the default
/// [`super::OBSERVATION_LAYOUT`] in the order of their fields; all off by default, so the
/// default observation is the 39 values.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObservationOptions {
    /// The ground's height above the task line ahead of the tip
    /// ([`super::SURFACE_AHEAD_LAYOUT`], [`super::Episode::surface_ahead`]). Default off.
    pub surface_ahead: bool,
}

/// Limits that end an episode early.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Limits {
    /// Terminate when the tip is farther than this from its reference point, m. Default 1.0
    /// (the tip has left the task's workspace).
    pub max_tracking_error_m: f64,
    /// Terminate when the tip is deeper than this below the task line, m. Default 0.3
    /// (digging, not scraping).
    pub max_dig_depth_m: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_tracking_error_m: 1.0,
            max_dig_depth_m: 0.3,
        }
    }
}

/// One episode's definition.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    /// Name, for tables.
    pub name: String,
    /// The straight line.
    pub line: LineSpec,
    /// Free space or scraping.
    pub contact: Contact,
    /// Payload in the bucket, kg (added to the plant's).
    pub payload_kg: f64,
    /// Parameter randomisation, drawn from the episode seed.
    pub randomization: Randomization,
    /// Resolver angle noise (standard deviation), rad.
    pub angle_noise_rad: f64,
    /// Pressure sensor noise (standard deviation), Pa.
    pub pressure_noise_pa: f64,
    /// Time after the end of the motion during which the reference holds its end point, s.
    /// Default 1.
    pub settle_s: f64,
    /// Seed used when `reset` is called without one.
    pub seed: u64,
    /// Reward weights.
    pub reward: RewardWeights,
    /// Early-termination limits.
    pub limits: Limits,
    /// Joint-range margin the reference must keep from the stroke ends, deg. Default 1.
    pub joint_margin_deg: f64,
    /// Plant parameters before randomisation.
    pub plant: PlantParams,
    /// Optional parts of the observation. Default: none.
    pub observation: ObservationOptions,
}

impl Default for Scenario {
    fn default() -> Self {
        Self {
            name: "free-0".into(),
            line: LineSpec::default(),
            contact: Contact::FreeSpace {},
            payload_kg: 0.0,
            randomization: Randomization::default(),
            angle_noise_rad: 0.0,
            pressure_noise_pa: 0.0,
            settle_s: 1.0,
            seed: 0,
            reward: RewardWeights::default(),
            limits: Limits::default(),
            joint_margin_deg: 1.0,
            plant: PlantParams::default(),
            observation: ObservationOptions::default(),
        }
    }
}

/// Why a scenario cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    /// A file could not be read or parsed.
    #[error("scenario file {path}: {message}")]
    File {
        /// Path.
        path: String,
        /// Message (names the field for parse errors).
        message: String,
    },
    /// A field is out of its declared range.
    #[error("invalid scenario field `{field}` = {value}: {reason}")]
    Field {
        /// Field name (dotted path from the scenario's root).
        field: String,
        /// Value.
        value: f64,
        /// Its range: ends, unit and source.
        reason: String,
    },
    /// A field the scenario may not set, and where its value belongs (`plant.soil`: the
    /// soil is the contact's).
    #[error("invalid scenario field `{field}`: {reason}")]
    Misplaced {
        /// Field name (dotted path from the scenario's root).
        field: String,
        /// Why, and where the value belongs.
        reason: String,
    },
    /// A scenario document that does not match the schema (the parser's message names
    /// the field), or whose `preset` is not a string.
    #[error("scenario JSON: {0}")]
    Json(String),
    /// Unknown preset name.
    #[error("unknown scenario preset `{0}` (known: {known}, {cuts})", known = PRESETS.join(", "), cuts = CUT_PRESETS.join(", "))]
    UnknownPreset(String),
}

/// Names of the presets: the paper's grid.
pub const PRESETS: [&str; 6] = [
    "free-m30",
    "free-0",
    "free-p30",
    "gravel-m30",
    "gravel-0",
    "gravel-p30",
];

/// Names of the cut presets: each soil preset
/// ([`SoilParams::PRESETS`]) cut 5, 10 and 15 cm deep along the level line, and a second
/// pass at 10 cm over the first's trench in the gravel.
pub const CUT_PRESETS: [&str; 13] = [
    "cut-loose-sand-5",
    "cut-loose-sand-10",
    "cut-loose-sand-15",
    "cut-gravel-5",
    "cut-gravel-10",
    "cut-gravel-15",
    "cut-dense-sandy-gravel-5",
    "cut-dense-sandy-gravel-10",
    "cut-dense-sandy-gravel-15",
    "cut-clay-5",
    "cut-clay-10",
    "cut-clay-15",
    "second-pass-gravel-10",
];

impl Scenario {
    /// A cut `depth_m` deep into the soil preset `soil` ([`SoilParams::preset`]) along the
    /// level line; `None` for an unknown soil.
    pub fn cut(soil: &str, depth_m: f64) -> Option<Self> {
        let soil_params = SoilParams::preset(soil)?;
        let mut s = Self::gravel(0.0);
        s.name = format!("cut-{soil}-{}", (depth_m * 100.0).round());
        s.contact = Contact::Scraping {
            soil: soil_params,
            depth_m,
            profile_m: Vec::new(),
        };
        Some(s)
    }

    /// The cut of [`Self::cut`] as a second pass: the terrain starts with the first
    /// pass's trench along the whole stroke (from 0.1 m beyond its start to 0.1 m beyond
    /// its end, at its depth), so the bucket meets the trench of the first.
    pub fn second_pass(soil: &str, depth_m: f64) -> Option<Self> {
        let mut s = Self::cut(soil, depth_m)?;
        s.name = format!("second-pass-{soil}-{}", (depth_m * 100.0).round());
        let len = s.line.length_m;
        if let Contact::Scraping { soil, .. } = &mut s.contact {
            soil.initial_trench_m = [-(len + 0.1), 0.1, depth_m];
        }
        Some(s)
    }

    /// The cut preset of `name` ([`CUT_PRESETS`]).
    fn cut_preset(name: &str) -> Option<Self> {
        let (second, rest) = match name.strip_prefix("second-pass-") {
            Some(r) => (true, r),
            None => (false, name.strip_prefix("cut-")?),
        };
        let (soil, cm) = rest.rsplit_once('-')?;
        let depth = match cm {
            "5" => 0.05,
            "10" => 0.10,
            "15" => 0.15,
            _ => return None,
        };
        if second {
            Self::second_pass(soil, depth)
        } else {
            Self::cut(soil, depth)
        }
    }

    /// Free-space line at `incline_deg`.
    pub fn free_space(incline_deg: f64) -> Self {
        Self {
            name: format!("free-{}", incline_tag(incline_deg)),
            line: LineSpec {
                incline_deg,
                ..LineSpec::default()
            },
            ..Self::default()
        }
    }

    /// Scraping gravel (USCS GP) along a line at `incline_deg`.
    pub fn gravel(incline_deg: f64) -> Self {
        Self {
            name: format!("gravel-{}", incline_tag(incline_deg)),
            line: LineSpec {
                incline_deg,
                ..LineSpec::default()
            },
            contact: Contact::Scraping {
                soil: SoilParams::default(),
                depth_m: 0.0,
                profile_m: Vec::new(),
            },
            ..Self::default()
        }
    }

    /// A named preset: the paper's grid (free space and gravel at -30, 0, +30 deg,
    /// [`PRESETS`]) or a cut ([`CUT_PRESETS`]).
    pub fn preset(name: &str) -> Result<Self, ScenarioError> {
        Ok(match name {
            "free-m30" => Self::free_space(-30.0),
            "free-0" => Self::free_space(0.0),
            "free-p30" => Self::free_space(30.0),
            "gravel-m30" => Self::gravel(-30.0),
            "gravel-0" => Self::gravel(0.0),
            "gravel-p30" => Self::gravel(30.0),
            other => {
                return Self::cut_preset(other)
                    .ok_or_else(|| ScenarioError::UnknownPreset(other.to_string()))
            }
        })
    }

    /// Reads a scenario file, JSON (`.json`) or TOML (any other extension), as
    /// [`Scenario::from_document`] reads it: its fields override those of the default
    /// scenario, or of the preset its `preset` key names. The server reads the same JSON
    /// text alike ([`Scenario::from_text`]).
    pub fn from_file(path: &std::path::Path) -> Result<Self, ScenarioError> {
        let file = |message: String| ScenarioError::File {
            path: path.display().to_string(),
            message,
        };
        let doc: serde_json::Value =
            crate::config_file::read(path).map_err(|e| file(e.to_string()))?;
        Self::from_document(doc).map_err(|e| match e {
            ScenarioError::Json(m) => file(m),
            other => file(other.to_string()),
        })
    }

    /// Parses a scenario text as a request carries it: empty for the default scenario, a
    /// preset name, or a JSON object read by [`Scenario::from_document`].
    pub fn from_text(text: &str) -> Result<Self, ScenarioError> {
        let t = text.trim();
        if t.is_empty() {
            return Ok(Scenario::default());
        }
        if !t.starts_with('{') {
            return Scenario::preset(t);
        }
        let doc: serde_json::Value =
            serde_json::from_str(t).map_err(|e| ScenarioError::Json(e.to_string()))?;
        Self::from_document(doc)
    }

    /// A scenario from a parsed document (a JSON object, or a TOML table converted to
    /// one). It is merged field by field (recursively) over the default scenario, or over
    /// its `"preset"`: a preset name, or itself such a document (read first), so `{"preset": "gravel-0", "payload_kg":
    /// 500, "line": {"incline_deg": 10}}` changes just those fields. An object whose `mode`
    /// tag differs from the base's (the contact mode) replaces it instead of merging.
    /// Unknown keys are refused.
    pub fn from_document(mut doc: serde_json::Value) -> Result<Self, ScenarioError> {
        let json = |e: serde_json::Error| ScenarioError::Json(e.to_string());
        let base = match doc.as_object_mut().and_then(|o| o.remove("preset")) {
            None => Scenario::default(),
            Some(serde_json::Value::String(name)) => Scenario::preset(&name)?,
            // A scenario object as the base: fields layered over a scenario (what the
            // Python client sends for `reset(options=...)` over a scenario of its own).
            // Its depth is bounded by the parser's recursion limit (serde_json: 128).
            // Its errors are named from the outer document (`preset.line.zz`).
            Some(inner @ serde_json::Value::Object(_)) => {
                Self::from_document(inner).map_err(|e| match e {
                    ScenarioError::Json(m) => ScenarioError::Json(match m.strip_prefix("at `") {
                        Some(rest) => format!("at `preset.{rest}"),
                        None => format!("in `preset`: {m}"),
                    }),
                    other => other,
                })?
            }
            Some(other) => {
                return Err(ScenarioError::Json(format!(
                    "`preset` must be a preset name or a scenario object, got {other}"
                )))
            }
        };
        let base_doc = serde_json::to_value(&base).map_err(json)?;
        let mut merged = base_doc.clone();
        merge(&mut merged, doc.clone());
        Scenario::deserialize(&merged).map_err(|e| {
            let reads =
                |d: &serde_json::Value| Scenario::deserialize(d).err().map(|e| e.to_string());
            match culprit(&base_doc, &doc, &e.to_string(), reads) {
                Some(path) => ScenarioError::Json(format!("at `{path}`: {e}")),
                None => json(e),
            }
        })
    }

    /// The default scenario as a complete document (compact JSON): every field with its
    /// default, the plant's per-link sections keyed by link
    /// (`plant.hydraulics.valves.boom`). [`Scenario::from_text`] reads it back to the
    /// default scenario, field for field; the server publishes it in its `Spec`
    /// (`default_scenario_json`), so that a client sees every default and can send it,
    /// or any part of it, back.
    pub fn default_document() -> String {
        serde_json::to_string(&Scenario::default()).expect("a scenario serialises")
    }

    /// Checks the fields that are the scenario's own and its line against their declared
    /// ranges ([`SCENARIO_RANGES`]; the plant is checked when the episode is built), and
    /// the plant's fields that the scenario replaces: `plant.soil` must be absent (the soil
    /// is the contact's), `plant.sensors`' noises within their ranges (the episode takes
    /// the scenario's own, `angle_noise_rad` and `pressure_noise_pa`). The error names the
    /// field and its range.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        if self.plant.soil.is_some() {
            return Err(ScenarioError::Misplaced {
                field: "plant.soil".into(),
                reason: "the soil of a scenario is its contact's: give it as `contact.soil` of a \
                         scraping contact ({\"contact\": {\"mode\": \"scraping\", \"soil\": {...}}}); \
                         `plant.soil` must be absent or null"
                    .into(),
            });
        }
        self.check_fields().map_err(|e| match e {
            ParamError::NonPhysical {
                field,
                value,
                reason,
            } => ScenarioError::Field {
                field,
                value,
                reason,
            },
            other => ScenarioError::Json(other.to_string()),
        })
    }

    fn check_fields(&self) -> Result<(), ParamError> {
        let r = &self.reward;
        let l = &self.limits;
        let line = &self.line;
        let mut values = vec![
            self.payload_kg,
            self.angle_noise_rad,
            self.pressure_noise_pa,
            self.settle_s,
            self.joint_margin_deg,
            r.vertical_weight,
            r.vertical_scale_m,
            r.joint_weight,
            r.joint_scale_deg,
            r.command_rate_weight,
            r.command_rate_scale,
            l.max_tracking_error_m,
            l.max_dig_depth_m,
            line.incline_deg,
            line.length_m,
            line.duration_s,
        ];
        debug_assert_eq!(values.len(), SCENARIO_RANGES.len() - 1);
        values.push(match &self.contact {
            Contact::Scraping { depth_m, .. } => *depth_m,
            Contact::FreeSpace {} => 0.0,
        });
        for ((field, range), v) in SCENARIO_RANGES.iter().zip(values) {
            check(field, v, *range)?;
        }
        // The plant's sensor noises, replaced by the scenario's own, are still its fields:
        // within their ranges, as a parameter file's are.
        let sensors = &self.plant.sensors;
        check(
            "plant.sensors.angle_noise_rad",
            sensors.angle_noise_rad,
            ANGLE_NOISE,
        )?;
        check(
            "plant.sensors.pressure_noise_pa",
            sensors.pressure_noise_pa,
            PRESSURE_NOISE,
        )?;
        check(
            "line.ramp_s",
            line.ramp_s,
            Range::new(
                End::Open(0.0),
                End::Closed(0.5 * line.duration_s),
                "s",
                "at most line.duration_s / 2: a ramp up and a ramp down",
            ),
        )?;
        // Optional: declared where absent, so that the declaration lists them.
        match line.attack_deg {
            Some(a) => check("line.attack_deg", a, ATTACK)?,
            None => declare("line.attack_deg", ATTACK),
        }
        match line.start_m {
            Some([x, y]) => {
                check("line.start_m[0]", x, START)?;
                check("line.start_m[1]", y, START)?;
            }
            None => {
                declare("line.start_m[0]", START);
                declare("line.start_m[1]", START);
            }
        }
        let total = r.vertical_weight + r.joint_weight + r.command_rate_weight;
        check(
            "reward weights (vertical_weight + joint_weight + command_rate_weight)",
            total,
            Range::up_to(
                1.0 + 1e-12,
                "1",
                "must sum to at most 1: the reward then lies in [0, 1]",
            ),
        )?;
        self.randomization.validate()
    }
}

/// The attack angle's range: [-180, 180] deg (any direction of the bucket line).
const ATTACK: Range = Range::closed(-180.0, 180.0, "deg", "admissible: any direction");
/// A start point's coordinates: within 20 m of the boom foot (the front reaches 10 m).
const START: Range = Range::closed(
    -20.0,
    20.0,
    "m",
    "admissible: twice the front's 10.06 m reach",
);

/// The declared ranges of the scenario's own numeric fields (in [`Scenario::validate`]'s
/// order; `contact.depth_m` only for a scraping contact). The plant's sensor noises
/// (`plant.sensors.*`, which the scenario's replace), the line's `ramp_s`, `attack_deg`
/// and `start_m`, the reward weights' sum and the randomisation are checked after them;
/// the plant's fields have their own declarations in [`crate::params`].
pub const SCENARIO_RANGES: [(&str, Range); 17] = [
    (
        "payload_kg",
        Range::up_to(
            5000.0,
            "kg",
            "admissible: a 0.92 m^3 bucket of 2 t/m^3 soil holds about 1.9 t",
        ),
    ),
    (
        "angle_noise_rad",
        Range::up_to(
            0.0175,
            "rad",
            "admissible: up to 1 deg, far above a 14-bit resolver's 0.38 mrad step",
        ),
    ),
    (
        "pressure_noise_pa",
        Range::up_to(1e6, "Pa", "admissible: up to 10 bar"),
    ),
    (
        "settle_s",
        Range::up_to(
            30.0,
            "s",
            "admissible: a served episode (line.duration_s + settle_s) is at most 30 s; default 1",
        ),
    ),
    (
        "joint_margin_deg",
        Range::up_to(20.0, "deg", "admissible: a margin inside the stroke range"),
    ),
    (
        "reward.vertical_weight",
        Range::up_to(1.0, "1", "weights sum to at most 1"),
    ),
    (
        "reward.vertical_scale_m",
        Range::closed(
            1e-4,
            10.0,
            "m",
            "admissible: 0.1 mm to 10 m; default 5 mm (v0: 2 cm)",
        ),
    ),
    (
        "reward.joint_weight",
        Range::up_to(1.0, "1", "weights sum to at most 1"),
    ),
    (
        "reward.joint_scale_deg",
        Range::closed(
            1e-3,
            180.0,
            "deg",
            "admissible: 0.001-180 deg; default 1 (v0: 2)",
        ),
    ),
    (
        "reward.command_rate_weight",
        Range::up_to(1.0, "1", "weights sum to at most 1"),
    ),
    (
        "reward.command_rate_scale",
        Range::closed(
            1e-4,
            10.0,
            "1",
            "admissible: the command changes by at most 2 sqrt 3",
        ),
    ),
    (
        "limits.max_tracking_error_m",
        Range::closed(
            1e-3,
            1e3,
            "m",
            "admissible: 1 mm to 1 km (no limit in practice); default 1 m",
        ),
    ),
    (
        "limits.max_dig_depth_m",
        Range::closed(
            1e-3,
            1e3,
            "m",
            "admissible: 1 mm to 1 km (no limit in practice); default 0.3 m",
        ),
    ),
    (
        "line.incline_deg",
        Range::closed(
            -45.0,
            45.0,
            "deg",
            "the placements' table (the paper: -30, 0, 30)",
        ),
    ),
    (
        "line.length_m",
        Range::closed(0.01, 20.0, "m", "admissible: 1 cm to 20 m; the paper's 4 m"),
    ),
    (
        "line.duration_s",
        Range::closed(
            0.1,
            600.0,
            "s",
            "admissible: 0.1-600 s (served: at most 30 s with settle_s); the paper's 8 s",
        ),
    ),
    (
        "contact.depth_m",
        Range::closed(-0.5, 0.5, "m", "admissible: the bucket's height"),
    ),
];

fn incline_tag(deg: f64) -> String {
    if deg == 0.0 {
        "0".into()
    } else if deg < 0.0 {
        format!("m{}", -deg)
    } else {
        format!("p{deg}")
    }
}
