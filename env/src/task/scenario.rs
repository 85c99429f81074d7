//! Scenarios: everything that defines an episode of the scraping task, as serde data.

use super::reference::LineSpec;
use crate::params::{PlantParams, SoilParams};
use crate::randomize::Randomization;
use serde::{Deserialize, Serialize};

/// Contact mode of an episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "mode", rename_all = "snake_case", deny_unknown_fields)]
pub enum Contact {
    /// No soil: the tip moves in free space (the paper's free-space experiments).
    FreeSpace,
    /// The task surface is soil that the bucket scrapes along (the paper's gravel runs).
    Scraping {
        /// Soil properties; `incline_rad` and `point_m` are replaced by the task line's.
        #[serde(default)]
        soil: SoilParams,
        /// Height of the soil surface above the task line (along its normal), m. 0: the
        /// line lies on the surface; positive: the bucket cuts below the surface.
        #[serde(default)]
        depth_m: f64,
    },
}

/// Weights and scales of the reward terms (see [`crate::task::Episode`]). Each term is
/// `weight * g(x)` with `g(x) = x^2 / (1 + x^2)` in [0, 1) of its error over its scale, so
/// with weights summing to at most 1 the reward `1 - sum` lies in [0, 1].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RewardWeights {
    /// Weight of the vertical (surface-normal) tip error term. Default 0.8.
    pub vertical_weight: f64,
    /// Scale of the vertical tip error, m. Default 0.02: an error of 2 cm costs half the
    /// weight, the paper's 4 cm band 80 % of it.
    pub vertical_scale_m: f64,
    /// Weight of the joint-error term (mean over boom, arm, bucket). Default 0.1.
    pub joint_weight: f64,
    /// Scale of each joint error, deg. Default 2 (the arm's error scale in Figs. 12-15).
    pub joint_scale_deg: f64,
    /// Weight of the command-rate term. Default 0.1.
    pub command_rate_weight: f64,
    /// Scale of the command change per step (Euclidean norm over the three valves), 1.
    /// Default 0.1.
    pub command_rate_scale: f64,
}

impl Default for RewardWeights {
    fn default() -> Self {
        Self {
            vertical_weight: 0.8,
            vertical_scale_m: 0.02,
            joint_weight: 0.1,
            joint_scale_deg: 2.0,
            command_rate_weight: 0.1,
            command_rate_scale: 0.1,
        }
    }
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
}

impl Default for Scenario {
    fn default() -> Self {
        Self {
            name: "free-0".into(),
            line: LineSpec::default(),
            contact: Contact::FreeSpace,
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
    /// A field is out of range.
    #[error("invalid scenario field `{field}` = {value}: {reason}")]
    Field {
        /// Field name.
        field: &'static str,
        /// Value.
        value: f64,
        /// Constraint.
        reason: &'static str,
    },
    /// A scenario document that does not match the schema (the parser's message names
    /// the field), or whose `preset` is not a string.
    #[error("scenario JSON: {0}")]
    Json(String),
    /// Unknown preset name.
    #[error("unknown scenario preset `{0}` (known: {known})", known = PRESETS.join(", "))]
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

impl Scenario {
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
            },
            ..Self::default()
        }
    }

    /// A named preset of the paper's grid (free space and gravel at -30, 0, +30 deg).
    pub fn preset(name: &str) -> Result<Self, ScenarioError> {
        Ok(match name {
            "free-m30" => Self::free_space(-30.0),
            "free-0" => Self::free_space(0.0),
            "free-p30" => Self::free_space(30.0),
            "gravel-m30" => Self::gravel(-30.0),
            "gravel-0" => Self::gravel(0.0),
            "gravel-p30" => Self::gravel(30.0),
            other => return Err(ScenarioError::UnknownPreset(other.to_string())),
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
            Some(inner @ serde_json::Value::Object(_)) => Self::from_document(inner)?,
            Some(other) => {
                return Err(ScenarioError::Json(format!(
                    "`preset` must be a preset name or a scenario object, got {other}"
                )))
            }
        };
        let mut merged = serde_json::to_value(&base).map_err(json)?;
        merge(&mut merged, doc);
        serde_json::from_value(merged).map_err(json)
    }

    /// Checks the fields that are the scenario's own (the line and the plant are checked
    /// when the episode is built).
    pub fn validate(&self) -> Result<(), ScenarioError> {
        let bad = |field, value, reason| {
            Err(ScenarioError::Field {
                field,
                value,
                reason,
            })
        };
        if !(self.payload_kg.is_finite() && self.payload_kg >= 0.0 && self.payload_kg <= 5000.0) {
            return bad("payload_kg", self.payload_kg, "must be in [0, 5000]");
        }
        if !(self.angle_noise_rad.is_finite() && self.angle_noise_rad >= 0.0) {
            return bad("angle_noise_rad", self.angle_noise_rad, "must be >= 0");
        }
        if !(self.pressure_noise_pa.is_finite() && self.pressure_noise_pa >= 0.0) {
            return bad("pressure_noise_pa", self.pressure_noise_pa, "must be >= 0");
        }
        if !(self.joint_margin_deg.is_finite() && (0.0..=20.0).contains(&self.joint_margin_deg)) {
            return bad(
                "joint_margin_deg",
                self.joint_margin_deg,
                "must be in [0, 20]",
            );
        }
        let r = &self.reward;
        for (field, v) in [
            ("reward.vertical_scale_m", r.vertical_scale_m),
            ("reward.joint_scale_deg", r.joint_scale_deg),
            ("reward.command_rate_scale", r.command_rate_scale),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, v, "must be > 0");
            }
        }
        for (field, v) in [
            ("reward.vertical_weight", r.vertical_weight),
            ("reward.joint_weight", r.joint_weight),
            ("reward.command_rate_weight", r.command_rate_weight),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(field, v, "must be >= 0");
            }
        }
        let total = r.vertical_weight + r.joint_weight + r.command_rate_weight;
        if total > 1.0 + 1e-12 {
            return bad(
                "reward weights",
                total,
                "must sum to at most 1 (the reward then lies in [0, 1])",
            );
        }
        let l = &self.limits;
        for (field, v) in [
            ("limits.max_tracking_error_m", l.max_tracking_error_m),
            ("limits.max_dig_depth_m", l.max_dig_depth_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, v, "must be > 0");
            }
        }
        if let Contact::Scraping { depth_m, .. } = &self.contact {
            if !(depth_m.is_finite() && depth_m.abs() <= 0.5) {
                return bad("contact.depth_m", *depth_m, "must be within [-0.5, 0.5]");
            }
        }
        self.randomization
            .validate()
            .map_err(|_| ScenarioError::Field {
                field: "randomization",
                value: f64::NAN,
                reason: "ranges must be in [0, 1) and payload 0 <= min <= max",
            })
    }
}

/// Writes `over` onto `base`: objects key by key (recursively), anything else replaces. An
/// object whose `mode` differs from the base's replaces it whole (another enum variant).
fn merge(base: &mut serde_json::Value, over: serde_json::Value) {
    use serde_json::Value;
    match (base, over) {
        (Value::Object(b), Value::Object(o)) => {
            let retag = matches!((b.get("mode"), o.get("mode")), (Some(x), Some(y)) if x != y);
            if retag {
                *b = o;
                return;
            }
            for (k, v) in o {
                match b.get_mut(&k) {
                    Some(slot) => merge(slot, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (slot, v) => *slot = v,
    }
}

fn incline_tag(deg: f64) -> String {
    if deg == 0.0 {
        "0".into()
    } else if deg < 0.0 {
        format!("m{}", -deg)
    } else {
        format!("p{deg}")
    }
}
