//! The declared ranges the `Spec` publishes: every `(field, range)` that admission checks,
//! in its order ([`served_ranges`]): the admission's own bounds first (the fixed control
//! period, the episode's length, the substeps: [`crate::AdmissionLimits`]), then every
//! range that validation ([`Episode::validate_scenario`]) checks, recorded while it
//! validates the gravel preset ([`excavator_env::params::check::declared`]), named from
//! the scenario's root as the error messages name them, then the bound of the built
//! plant's resolver noise against its joint ranges. A coupled range's ends are those of
//! the gravel preset's fields (the default plant's).

use crate::admission::{
    control_period_why, narrowest_joint_range, noise_bound, AdmissionLimits, CONTROL_PERIOD_S,
    EPISODE_WHY, NOISE_WHY, SUBSTEPS_WHY,
};
use excavator_env::params::check::{declared, End, Range};
use excavator_env::task::{Contact, Episode, Scenario};
use excavator_protocol::{FieldRange, RangeEnd};
use std::sync::OnceLock;

/// The scenario the ranges are declared on: the gravel preset, the default scenario with
/// a scraping contact, so that the soil's fields are checked too.
pub const RANGES_SCENARIO: &str = "gravel-0";

/// The name of the condition on the episode's length (the two fields' sum).
pub const EPISODE_LENGTH: &str = "episode length (line.duration_s + settle_s)";

fn end(e: End) -> RangeEnd {
    match e {
        End::Unbounded => RangeEnd::Unbounded,
        End::Open(v) => RangeEnd::Open(v),
        End::Closed(v) => RangeEnd::Closed(v),
    }
}

/// Whether a range's ends are another field's (its source says so: "must be below ...",
/// "at most line.duration_s / 2", "must sum to at most 1"), the rule of WIRE.md's table.
pub fn is_coupled(r: &Range) -> bool {
    r.why().starts_with("must") || r.why().starts_with("at most")
}

fn field_range(field: String, r: &Range) -> FieldRange {
    FieldRange {
        field,
        low: end(r.lo()),
        high: end(r.hi()),
        unit: r.unit().to_string(),
        source: r.why().to_string(),
        coupled: is_coupled(r),
    }
}

/// The field's path in a declared name: the name without the note messages add after a
/// path (`lines.head_area_m2[0] (boom)` is `lines.head_area_m2[0]`); a condition on
/// several fields (`reward weights (...)`, no path) keeps its whole name.
fn path_of(name: &str) -> &str {
    match name.split_once(" (") {
        Some((path, _)) if !path.contains(' ') => path,
        _ => name,
    }
}

/// Every declared range, in the order admission checks them, named from the scenario's
/// root. `validate_scenario` checks the scenario's own fields first (named from the root
/// already), then the plant's (named within `plant`), then a scraping contact's soil
/// (named within `contact`): the split points are where the scenario's own validation,
/// recorded alone, ends, and where the same scenario in free space (no soil) ends.
fn compute() -> Vec<FieldRange> {
    let sc = Scenario::preset(RANGES_SCENARIO).expect("a preset");
    let all = declared(|| Episode::validate_scenario(&sc));
    let own = declared(|| sc.validate()).len();
    let free = Scenario {
        contact: Contact::FreeSpace {},
        ..sc.clone()
    };
    let plant_end = declared(|| Episode::validate_scenario(&free)).len();
    let mut out: Vec<FieldRange> = Vec::new();
    for (i, (name, r)) in all.iter().enumerate() {
        let prefix = if i < own {
            ""
        } else if i < plant_end {
            "plant."
        } else {
            "contact."
        };
        let f = field_range(format!("{prefix}{}", path_of(name)), r);
        // A field checked twice alike is declared once (`plant.sensors.angle_noise_rad`:
        // the plant's own value, then the scenario's that replaces it).
        if !out.contains(&f) {
            out.push(f);
        }
    }
    out
}

/// The ranges validation checks ([`Episode::validate_scenario`] on the gravel preset),
/// named from the scenario's root, each once, in its order (computed once).
pub fn declared_ranges() -> &'static [FieldRange] {
    static RANGES: OnceLock<Vec<FieldRange>> = OnceLock::new();
    RANGES.get_or_init(compute)
}

/// The narrowest joint range of the gravel preset's plant, rad (computed once).
fn preset_narrowest_joint_range() -> f64 {
    static NARROWEST: OnceLock<f64> = OnceLock::new();
    *NARROWEST.get_or_init(|| {
        let sc = Scenario::preset(RANGES_SCENARIO).expect("a preset");
        let plant = excavator_env::Plant::new(sc.plant).expect("the preset's plant");
        narrowest_joint_range(&plant)
    })
}

/// Every range a server with admission bounds `a` checks, in its order (the `Spec`'s
/// `ranges`): the admission's own bounds (checked before validation), the
/// [`declared_ranges`] of validation, and the built plant's resolver-noise bound.
pub fn served_ranges(a: &AdmissionLimits) -> Vec<FieldRange> {
    let mut out = vec![
        FieldRange {
            field: "plant.integrator.control_period_s".into(),
            low: RangeEnd::Closed(CONTROL_PERIOD_S),
            high: RangeEnd::Closed(CONTROL_PERIOD_S),
            unit: "s".into(),
            source: control_period_why(),
            coupled: false,
        },
        FieldRange {
            field: EPISODE_LENGTH.into(),
            low: RangeEnd::Unbounded,
            high: RangeEnd::Closed(a.max_episode_s),
            unit: "s".into(),
            source: EPISODE_WHY.into(),
            coupled: true,
        },
        FieldRange {
            field: "plant.integrator.substeps".into(),
            low: RangeEnd::Closed(0.0),
            high: RangeEnd::Closed(a.max_substeps as f64),
            unit: "1".into(),
            source: SUBSTEPS_WHY.into(),
            coupled: false,
        },
    ];
    out.extend_from_slice(declared_ranges());
    out.push(FieldRange {
        field: "angle_noise_rad".into(),
        low: RangeEnd::Unbounded,
        high: RangeEnd::Closed(noise_bound(preset_narrowest_joint_range())),
        unit: "rad".into(),
        source: NOISE_WHY.into(),
        coupled: true,
    });
    out
}

/// WIRE.md's "Scenario and parameter ranges" table, generated from the
/// [`served_ranges`] of the default admission bounds: one row per field, the three links'
/// entries (`<link>`) and the elements of an array (`[i]`) folded where their ranges
/// agree (an array whose elements differ, `contact.soil.initial_trench_m`, keeps a row
/// per element); conditions on several fields (the reward weights' sum, the episode's
/// length) are left to the text.
pub fn ranges_table() -> String {
    // (the field with `<link>`, the rest of its row) per entry, in order.
    let mut entries: Vec<(String, String)> = Vec::new();
    for r in &served_ranges(&AdmissionLimits::default()) {
        if r.field.contains(' ') {
            continue;
        }
        let mut field = r.field.clone();
        for link in ["boom", "arm", "bucket"] {
            field = field.replace(&format!(".{link}."), ".<link>.");
        }
        let range = if r.coupled {
            "see source".to_string()
        } else {
            interval(r)
        };
        entries.push((field, format!("{range} | {} | {} |", r.unit, r.source)));
    }
    // A list's generic entry (`contact.profile_m[i][0]`) is written as it is.
    let folded = |f: &str| {
        let mut f = f.to_string();
        if !f.contains("[i]") {
            for i in 0..3 {
                f = f.replace(&format!("[{i}]"), "[i]");
            }
        }
        f
    };
    let mut rows: Vec<String> = Vec::new();
    for (field, rest) in &entries {
        let name = folded(field);
        // Folded only where every element's rows are the same.
        let rests = |f: &String| {
            let mut v: Vec<&String> = entries
                .iter()
                .filter(|(g, _)| g == f)
                .map(|(_, r)| r)
                .collect();
            v.dedup();
            v
        };
        let elements: Vec<&String> = entries
            .iter()
            .map(|(g, _)| g)
            .filter(|g| folded(g) == name)
            .collect();
        let agree = elements.windows(2).all(|w| rests(w[0]) == rests(w[1]));
        let shown = if agree { name } else { field.clone() };
        let row = format!("| `{shown}` | {rest}");
        if !rows.contains(&row) {
            rows.push(row);
        }
    }
    let mut t = String::from("| field | range | unit | source |\n|---|---|---|---|\n");
    for r in rows {
        t.push_str(&r);
        t.push('\n');
    }
    t
}

/// A range's interval as the error messages write it, e.g. `(0, 100]`.
fn interval(r: &FieldRange) -> String {
    let back = |e: RangeEnd| match e {
        RangeEnd::Unbounded => End::Unbounded,
        RangeEnd::Open(v) => End::Open(v),
        RangeEnd::Closed(v) => End::Closed(v),
    };
    Range::new(back(r.low), back(r.high), "", "").interval()
}
