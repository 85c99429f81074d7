//! Parameter paths: one numeric field of [`PlantParams`] named as the validation messages
//! name it (`hydraulics.bulk_modulus_pa`, `actuators.boom.coulomb_friction_n`,
//! `hydraulics.valves.arm.meter_in_area_m2`, `actuators.pin_radius_m[2]`, `soil.cohesion_pa`).
//!
//! The paths are read off the serde form of the parameters, so a field added to any
//! section has its path without a change here. A section of a link (the three valves,
//! written keyed by link) is named by its link (`valves.boom`) or by its index
//! (`valves[0]`); an element of an array of numbers by its index (`pin_radius_m[0]`).
//! [`canonical`] writes the form the validation messages use, under which [`range`]
//! finds the declared range.

use super::check::{declared, Range};
use super::constants::LINK_NAMES;
use super::PlantParams;
use crate::error::ParamError;
use serde_json::Value;

/// Why a path cannot be read or written.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PathError {
    /// No such field (`at` is the first part of the path that does not exist).
    #[error("parameter path `{path}`: no field `{at}` here")]
    Unknown {
        /// The path as given.
        path: String,
        /// The part of it not found.
        at: String,
    },
    /// The path names a section, a switch or a count, not a real number.
    #[error("parameter path `{path}` is not a real-valued field ({what})")]
    NotReal {
        /// The path as given.
        path: String,
        /// What it names instead.
        what: &'static str,
    },
    /// The path is under `soil` but these parameters have no soil surface.
    #[error("parameter path `{path}`: these parameters have no [soil] section")]
    NoSoil {
        /// The path as given.
        path: String,
    },
    /// The value was written but the parameters do not validate (the field's range).
    #[error(transparent)]
    Invalid(#[from] ParamError),
}

/// One step of a path: a field name or an array index.
#[derive(Debug, Clone, PartialEq)]
enum Key {
    Field(String),
    Index(usize),
}

/// Splits `a.b[2].c` into keys; a link name after a dot stays a field name here and is
/// turned into an index where the value is an array.
fn keys(path: &str) -> Result<Vec<Key>, PathError> {
    let unknown = |at: &str| PathError::Unknown {
        path: path.to_string(),
        at: at.to_string(),
    };
    let mut out = Vec::new();
    for part in path.split('.') {
        let (name, mut rest) = match part.find('[') {
            Some(k) => (&part[..k], &part[k..]),
            None => (part, ""),
        };
        if name.is_empty() && out.is_empty() {
            return Err(unknown(part));
        }
        if !name.is_empty() {
            out.push(Key::Field(name.to_string()));
        }
        while !rest.is_empty() {
            let close = rest.find(']').ok_or_else(|| unknown(part))?;
            let i: usize = rest[1..close].parse().map_err(|_| unknown(part))?;
            out.push(Key::Index(i));
            rest = &rest[close + 1..];
            if !rest.is_empty() && !rest.starts_with('[') {
                return Err(unknown(part));
            }
        }
    }
    Ok(out)
}

/// The leaf at `path` in `doc`, mutable, checked to be a real number.
fn leaf<'a>(doc: &'a mut Value, path: &str) -> Result<&'a mut Value, PathError> {
    let mut v = doc;
    for k in keys(path)? {
        let at = match &k {
            Key::Field(f) => f.clone(),
            Key::Index(i) => format!("[{i}]"),
        };
        let next = match (k, v) {
            (Key::Field(f), Value::Array(a)) => LINK_NAMES
                .iter()
                .position(|l| *l == f)
                .and_then(|i| a.get_mut(i)),
            (Key::Field(f), Value::Object(m)) => m.get_mut(&f),
            (Key::Index(i), Value::Array(a)) => a.get_mut(i),
            // A section keyed by link (the valves) by its link's index.
            (Key::Index(i), Value::Object(m)) => LINK_NAMES.get(i).and_then(|l| m.get_mut(*l)),
            (_, Value::Null) if path.starts_with("soil") => {
                return Err(PathError::NoSoil {
                    path: path.to_string(),
                })
            }
            _ => None,
        };
        v = next.ok_or_else(|| PathError::Unknown {
            path: path.to_string(),
            at,
        })?;
    }
    match v {
        Value::Number(x) if x.is_f64() => Ok(v),
        Value::Number(_) => Err(PathError::NotReal {
            path: path.to_string(),
            what: "an integer count",
        }),
        Value::Bool(_) => Err(PathError::NotReal {
            path: path.to_string(),
            what: "a switch",
        }),
        Value::Null if path.starts_with("soil") => Err(PathError::NoSoil {
            path: path.to_string(),
        }),
        _ => Err(PathError::NotReal {
            path: path.to_string(),
            what: "a section or a name",
        }),
    }
}

fn to_doc(params: &PlantParams) -> Value {
    serde_json::to_value(params).expect("parameters serialise")
}

/// The value at `path`.
pub fn get(params: &PlantParams, path: &str) -> Result<f64, PathError> {
    let mut doc = to_doc(params);
    let v = leaf(&mut doc, path)?;
    Ok(v.as_f64().expect("checked real"))
}

/// A copy of `params` with each `(path, value)` written, validated as a whole: the error
/// names the first path that does not exist or the first field out of its range.
pub fn set(params: &PlantParams, values: &[(&str, f64)]) -> Result<PlantParams, PathError> {
    let mut doc = to_doc(params);
    for (path, x) in values {
        let v = leaf(&mut doc, path)?;
        *v = serde_json::Number::from_f64(*x)
            .map(Value::Number)
            .ok_or_else(|| {
                PathError::Invalid(ParamError::NonPhysical {
                    field: canonical(path).unwrap_or_else(|_| path.to_string()),
                    value: *x,
                    reason: "must be finite".into(),
                })
            })?;
    }
    let p: PlantParams = serde_json::from_value(doc).map_err(|e| {
        PathError::Invalid(ParamError::Parse {
            path: "(parameter paths)".into(),
            message: e.to_string(),
        })
    })?;
    p.validate()?;
    Ok(p)
}

/// `path` as the validation messages write it: an element of an array of sections by
/// its link name, an element of an array of numbers by `[i]`.
pub fn canonical(path: &str) -> Result<String, PathError> {
    let ks = keys(path)?;
    let mut s = String::new();
    let n = ks.len();
    for (j, k) in ks.into_iter().enumerate() {
        match k {
            Key::Field(f) => {
                if !s.is_empty() {
                    s.push('.');
                }
                s.push_str(&f);
            }
            Key::Index(i) if j + 1 < n => {
                s.push('.');
                s.push_str(LINK_NAMES.get(i).copied().unwrap_or("?"));
            }
            Key::Index(i) => s.push_str(&format!("[{i}]")),
        }
    }
    Ok(s)
}

/// The declared range of the field at `path` (unit, ends, source), as validation of
/// `params` checks it; `None` where validation checks the field by a coupled condition
/// only.
pub fn range(params: &PlantParams, path: &str) -> Result<Option<Range>, PathError> {
    get(params, path)?;
    let name = canonical(path)?;
    Ok(declared(|| params.validate())
        .into_iter()
        .find(|(f, _)| *f == name)
        .map(|(_, r)| r))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_and_writes_fields_by_link_name_index_and_nesting() {
        let p = PlantParams::default();
        let b = p.hydraulics.bulk_modulus_pa;
        assert_eq!(get(&p, "hydraulics.bulk_modulus_pa").unwrap(), b);
        let a = p.hydraulics.valves[1].meter_in_area_m2;
        assert_eq!(
            get(&p, "hydraulics.valves.arm.meter_in_area_m2").unwrap(),
            a
        );
        assert_eq!(get(&p, "hydraulics.valves[1].meter_in_area_m2").unwrap(), a);
        let q = set(
            &p,
            &[
                ("hydraulics.valves.arm.meter_in_area_m2", 2.0 * a),
                ("actuators.pin_radius_m[2]", 0.05),
            ],
        )
        .unwrap();
        assert_eq!(q.hydraulics.valves[1].meter_in_area_m2, 2.0 * a);
        assert_eq!(q.hydraulics.valves[0], p.hydraulics.valves[0]);
        assert_eq!(q.actuators.pin_radius_m, [0.045, 0.045, 0.05]);
        assert_eq!(
            canonical("hydraulics.valves[1].leakage_m3pspa").unwrap(),
            "hydraulics.valves.arm.leakage_m3pspa"
        );
    }

    #[test]
    fn refuses_unknown_paths_counts_and_values_out_of_range_naming_them() {
        let p = PlantParams::default();
        let e = get(&p, "hydraulics.bulk_modulus").unwrap_err();
        assert!(e.to_string().contains("bulk_modulus"), "{e}");
        let e = get(&p, "actuators.boom.count").unwrap_err();
        assert!(matches!(e, PathError::NotReal { .. }), "{e}");
        let e = get(&p, "soil.cohesion_pa").unwrap_err();
        assert!(matches!(e, PathError::NoSoil { .. }), "{e}");
        let e = set(&p, &[("hydraulics.bulk_modulus_pa", -1.0)]).unwrap_err();
        assert!(e.to_string().contains("hydraulics.bulk_modulus_pa"), "{e}");
        assert!(set(&p, &[("hydraulics.bulk_modulus_pa", f64::NAN)]).is_err());
        assert!(get(&p, "actuators.pin_radius_m[7]").is_err());
        assert!(get(&p, "actuators.pin_radius_m[x]").is_err());
    }

    #[test]
    fn finds_the_declared_range_with_its_unit() {
        let p = PlantParams::default();
        let r = range(&p, "hydraulics.valves[2].bypass_residual")
            .unwrap()
            .unwrap();
        assert_eq!(r.unit(), "1");
        assert!(!r.contains(1.0) && r.contains(0.5));
        let r = range(&p, "hydraulics.bulk_modulus_pa").unwrap().unwrap();
        assert_eq!(r.unit(), "Pa");
    }
}
