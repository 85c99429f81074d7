//! The scenario document's schema: an unknown key is refused in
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

/// The scenario `doc` reads to, which must read and validate.
fn read(doc: Value) -> Scenario {
    let sc = Scenario::from_document(doc.clone()).unwrap_or_else(|e| panic!("{doc}: {e}"));
    sc.validate().unwrap_or_else(|e| panic!("{doc}: {e}"));
    sc
}

#[test]
fn one_field_of_a_links_section_is_changed_through_its_keyed_path_alone() {
    // `plant.hydraulics.valves.boom.overlap` as a path; the other 26
    // valve fields (and everything else) keep their defaults, the other links' own.
    for preset in ["free-0", "gravel-0"] {
        let base = Scenario::preset(preset).unwrap();
        for (link, doc) in [
            (0, json!({"valves": {"boom": {"overlap": 0.25}}})),
            (2, json!({"valves": {"bucket": {"overlap": 0.25}}})),
        ] {
            let got = read(json!({"preset": preset, "plant": {"hydraulics": doc}}));
            let mut want = base.clone();
            want.plant.hydraulics.valves[link].overlap = 0.25;
            assert_ne!(want, base);
            assert_eq!(got, want, "{preset}: {doc}");
        }
        // A holding valve's switch alone, likewise.
        let got = read(json!({"preset": preset,
            "plant": {"hydraulics": {"holding": {"arm": {"enabled": false}}}}}));
        let mut want = base.clone();
        want.plant.hydraulics.holding.arm.enabled = false;
        assert_eq!(got, want, "{preset}");
    }
    // A parameter file reads the keyed form alike (no merge over a base document there:
    // the section fills each link's left-out fields with that link's defaults, the
    // bucket's own meter-in area, not the boom's).
    let dir = std::env::temp_dir().join(format!("excavator-keyed-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("plant.toml");
    std::fs::write(
        &file,
        "[hydraulics.valves.bucket]\noverlap = 0.25\n[hydraulics.holding.arm]\nenabled = false\n",
    )
    .unwrap();
    let got = excavator_env::PlantParams::from_file(&file).unwrap();
    let mut want = excavator_env::PlantParams::default();
    want.hydraulics.valves[2].overlap = 0.25;
    want.hydraulics.holding.arm.enabled = false;
    assert_eq!(got, want);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_valves_as_an_array_or_an_unknown_link_are_refused_naming_the_field() {
    // The form before protocol version 6, three complete valves in an array: refused at
    // its path, the message giving the keyed form.
    let valves =
        serde_json::to_value(excavator_env::PlantParams::default().hydraulics.valves).unwrap();
    let array = json!([valves["boom"], valves["arm"], valves["bucket"]]);
    for preset in ["free-0", "gravel-0"] {
        let m = refusal(json!({"preset": preset, "plant": {"hydraulics": {"valves": array}}}));
        assert!(
            m.contains("at `plant.hydraulics.valves`: `valves` is an object keyed by link")
                && m.contains("not an array"),
            "{m}"
        );
    }
    let m = refusal(json!({"plant": {"hydraulics": {"valves": {"stick": {"overlap": 0.2}}}}}));
    assert!(
        m.contains("at `plant.hydraulics.valves.stick`: unknown field `stick`"),
        "{m}"
    );
    let m = refusal(json!({"plant": {"hydraulics": {"valves": {"arm": {"overlap": "x"}}}}}));
    assert!(
        m.contains("at `plant.hydraulics.valves.arm.overlap`"),
        "{m}"
    );
}

#[test]
fn the_default_document_reads_back_to_the_default_scenario() {
    // What the server publishes (`Spec.default_scenario_json`): complete, keyed by link,
    // and read back field for field; every preset's document likewise.
    let text = Scenario::default_document();
    let doc: Value = serde_json::from_str(&text).unwrap();
    assert!(doc["plant"]["hydraulics"]["valves"]["boom"]["overlap"].is_number());
    assert_eq!(Scenario::from_text(&text).unwrap(), Scenario::default());
    for preset in excavator_env::task::scenario::PRESETS {
        let sc = Scenario::preset(preset).unwrap();
        let back = Scenario::from_text(&serde_json::to_string(&sc).unwrap()).unwrap();
        assert_eq!(back, sc, "{preset}");
    }
}

#[test]
fn a_list_of_the_wrong_length_is_refused_naming_it() {
    // A list replaces the base's whole: three numbers for the three links' lines.
    let m = refusal(json!({"plant": {"hydraulics": {"lines": {"head_area_m2": [1e-4]}}}}));
    assert!(
        m.contains("at `plant.hydraulics.lines.head_area_m2`") && m.contains("length"),
        "{m}"
    );
    let m = refusal(
        json!({"preset": "gravel-0", "contact": {"soil": {"initial_trench_m": [0.0, 1.0]}}}),
    );
    assert!(m.contains("at `contact.soil.initial_trench_m`"), "{m}");
    // The three numbers given read.
    let sc =
        read(json!({"plant": {"hydraulics": {"lines": {"head_area_m2": [1e-4, 2e-4, 3e-4]}}}}));
    assert_eq!(sc.plant.hydraulics.lines.head_area_m2, [1e-4, 2e-4, 3e-4]);
}
