//! The scenario document's schema (issue 31, items 4 and 5): an unknown key is refused in
//! every object of the document, each enum variant's included, with its path named; the
//! plant's fields that a scenario replaces are refused (`plant.soil`: the soil is the
//! contact's) or checked against their declared ranges (`plant.sensors`' noises).

use excavator_env::task::{Episode, Scenario, ScenarioError};
use serde_json::{json, Value};

/// The key no object of the schema has.
const UNKNOWN: &str = "zz_unknown";

/// The path of every object in `v` (dotted keys, `[i]` for array elements), the root's
/// (empty) first.
fn objects(v: &Value, path: &str, out: &mut Vec<String>) {
    match v {
        Value::Object(m) => {
            out.push(path.to_string());
            for (k, x) in m {
                let p = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                objects(x, &p, out);
            }
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                objects(x, &format!("{path}[{i}]"), out);
            }
        }
        _ => {}
    }
}

/// The value at the dotted path `path` of `v`, mutably.
fn at_mut<'a>(v: &'a mut Value, path: &str) -> &'a mut Value {
    if path.is_empty() {
        return v;
    }
    let mut v = v;
    for part in path.split('.') {
        let (key, index) = match part.split_once('[') {
            Some((k, i)) => (k, Some(i.trim_end_matches(']').parse::<usize>().unwrap())),
            None => (part, None),
        };
        v = &mut v[key];
        if let Some(i) = index {
            v = &mut v[i];
        }
    }
    v
}

/// The refusal of `doc`, which must not read.
fn refusal(doc: Value) -> String {
    match Scenario::from_document(doc.clone()) {
        Ok(_) => panic!("{doc} was read"),
        Err(e) => {
            assert!(matches!(e, ScenarioError::Json(_)), "{doc}: {e:?}");
            e.to_string()
        }
    }
}

#[test]
fn an_unknown_key_in_any_object_of_the_document_is_refused_naming_its_path() {
    let mut tried = 0;
    for preset in ["free-0", "gravel-0"] {
        let doc = serde_json::to_value(Scenario::preset(preset).unwrap()).unwrap();
        let mut paths = Vec::new();
        objects(&doc, "", &mut paths);
        for path in &paths {
            let key = if path.is_empty() {
                UNKNOWN.to_string()
            } else {
                format!("{path}.{UNKNOWN}")
            };
            // The whole document with the key added, over its preset, as a file or a
            // request writes it; also as text (the server's reading).
            let mut full = doc.clone();
            at_mut(&mut full, path)
                .as_object_mut()
                .unwrap()
                .insert(UNKNOWN.into(), json!(1));
            full["preset"] = json!(preset);
            let m = refusal(full.clone());
            assert!(
                m.contains(&format!("at `{key}`")) && m.contains("unknown field"),
                "{preset}, {key}: {m}"
            );
            let text = Scenario::from_text(&full.to_string())
                .unwrap_err()
                .to_string();
            assert_eq!(text, m);
            tried += 1;
        }
    }
    // The root, line, contact, randomization, reward, limits, observation, the plant's
    // sections and their parts (the three valves, the links, the base, ...), the soil.
    eprintln!("{tried} objects, each refused with its path");
    assert!(tried > 40, "{tried} objects");
}

#[test]
fn the_issue_cases_of_unknown_keys_are_refused_with_the_key_named() {
    // A free-space contact takes no key but its mode (serde's deny_unknown_fields does
    // nothing on a unit variant of a tagged enum; it is read through a struct of none).
    let m = refusal(json!({"contact": {"mode": "free_space", "zz": 1, "depth_m": 1e308}}));
    // serde_json's object is sorted: `depth_m` is met first.
    assert!(
        m.contains("at `contact.depth_m`: unknown field `depth_m`"),
        "{m}"
    );
    let m = refusal(json!({"contact": {"mode": "free_space", "zz": 1}}));
    assert!(m.contains("at `contact.zz`: unknown field `zz`"), "{m}");
    // Over a scraping base, a free-space contact replaces it (another mode), and still
    // takes no other key.
    let m = refusal(json!({"preset": "gravel-0", "contact": {"mode": "free_space", "soil": {}}}));
    assert!(m.contains("at `contact.soil`"), "{m}");
    // A key known elsewhere (`soil` is the contact's) is unknown where it is written.
    let m = refusal(json!({"preset": "gravel-0", "contact": {"soil": {"soil": 1}}}));
    assert!(m.contains("at `contact.soil.soil`"), "{m}");
    // A reward of the other kind replaces the base's and refuses an unknown key too.
    let m = refusal(json!({"reward": {"kind": "v0", "zz": 1}}));
    assert!(m.contains("at `reward.zz`"), "{m}");
    // A scenario object as the base is named from the outer document.
    let m = refusal(json!({"preset": {"preset": "gravel-0", "line": {"zz": 1}}}));
    assert!(m.contains("at `preset.line.zz`"), "{m}");
    // The contact's known keys still read, in both modes.
    for doc in [
        json!({"contact": {"mode": "free_space"}}),
        json!({"contact": {"mode": "scraping", "depth_m": 0.1, "profile_m": [[0.0, 0.0]]}}),
    ] {
        Scenario::from_document(doc.clone()).unwrap_or_else(|e| panic!("{doc}: {e}"));
    }
}

/// The refusal of a scenario that reads, by its validation.
fn invalid(doc: Value) -> String {
    let sc = Scenario::from_document(doc.clone()).unwrap_or_else(|e| panic!("{doc}: {e}"));
    let e = sc.validate().unwrap_err().to_string();
    // The episode is refused alike (nothing is built).
    let built = Episode::new(sc, 0).err().map(|e| e.to_string());
    assert_eq!(built.as_deref(), Some(e.as_str()), "{doc}");
    e
}

#[test]
fn the_plants_soil_is_refused_and_its_sensor_noises_are_checked() {
    // The soil is the contact's: a plant's soil, whatever it holds, is refused, saying so.
    for soil in [json!({"stiffness_npm": 1e300}), json!({})] {
        for preset in ["free-0", "gravel-0"] {
            let e = invalid(json!({"preset": preset, "plant": {"soil": soil}}));
            assert!(
                e.contains("`plant.soil`") && e.contains("`contact.soil`"),
                "{e}"
            );
        }
    }
    // Absent or null (as a parameter file without [soil] writes it) is the default.
    Scenario::from_document(json!({"plant": {"soil": null}}))
        .unwrap()
        .validate()
        .unwrap();
    // The plant's noises, which the scenario's own replace, within their declared ranges.
    for (field, bad, range) in [
        ("angle_noise_rad", 1.0, "[0, 0.0175] rad"),
        ("angle_noise_rad", -1e-9, "[0, 0.0175] rad"),
        ("pressure_noise_pa", 2e6, "[0, 1000000] Pa"),
    ] {
        let e = invalid(json!({"plant": {"sensors": {field: bad}}}));
        assert!(
            e.contains(&format!("`plant.sensors.{field}`")) && e.contains(range),
            "{field} = {bad}: {e}"
        );
    }
    let ok = json!({"plant": {"sensors": {"angle_noise_rad": 0.0175, "pressure_noise_pa": 1e6}}});
    Scenario::from_document(ok).unwrap().validate().unwrap();
}
