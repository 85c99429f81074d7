//! `excavator excite`, `simulate --log-out`, `identify` and the use of its result
//! (`eval --params`, `eval --randomize-from`, a scenario's `plant`), end to end through
//! the binary; a log into the end stops is fitted without them; bad logs write nothing.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_excavator"))
}

/// A folder of the calling test's own (tests run in parallel).
fn dir() -> PathBuf {
    let test = std::thread::current()
        .name()
        .unwrap_or("main")
        .replace("::", "-");
    let d = std::env::temp_dir()
        .join(format!("excavator-identify-{}", std::process::id()))
        .join(test);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().unwrap()
}

fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A 40 s log of the excitation recipe on a plant whose arm meter-in area is 20 % above
/// the default; returns its path.
fn synthetic_log(d: &Path) -> PathBuf {
    let exc = d.join("exc.csv");
    ok(&run(&[
        "excite",
        "--out",
        s(&exc),
        "--duration",
        "40",
        "--seed",
        "3",
    ]));
    let hidden = hidden_plant(d, "");
    simulate_log(d, &exc, &hidden, "40")
}

/// The hidden plant, written to `d`: the arm's meter-in area 1.38e-4 m^2 instead of
/// 1.15e-4 (by its path in the valves keyed by link, the other valve fields their
/// defaults), 0.5 bar pressure noise, and `extra` sections (`"pilot": {...}, `).
fn hidden_plant(d: &Path, extra: &str) -> PathBuf {
    let hidden = d.join("hidden.json");
    std::fs::write(
        &hidden,
        format!(
            r#"{{"hydraulics": {{"valves": {{"arm": {{"meter_in_area_m2": 1.38e-4}}}}}},
        {extra}"sensors": {{"pressure_noise_pa": 50000.0}}}}"#
        ),
    )
    .unwrap();
    hidden
}

/// `simulate --log-out` of the commands `exc` on `params` for `duration` s; the log.
fn simulate_log(d: &Path, exc: &Path, params: &Path, duration: &str) -> PathBuf {
    let log = d.join("log.csv");
    ok(&run(&[
        "simulate",
        "--commands",
        s(exc),
        "--params",
        s(params),
        "--duration",
        duration,
        "--out",
        s(&d.join("sim.csv")),
        "--log-out",
        s(&log),
        "--seed",
        "1",
    ]));
    log
}

#[test]
fn identify_recovers_the_meter_in_area_and_its_file_serves_eval_and_a_scenario() {
    let d = dir();
    let log = synthetic_log(&d);
    let out = d.join("fitted.toml");
    let md = ok(&run(&[
        "identify",
        "--log",
        s(&log),
        "--free",
        "hydraulics.valves.arm.meter_in_area_m2",
        "--out",
        s(&out),
        "--quiet",
    ]));
    assert!(md.contains("# Identification report"), "{md}");
    for f in [
        "fitted.toml",
        "fitted.report.json",
        "fitted.report.md",
        "fitted.svg",
    ] {
        assert!(d.join(f).exists(), "{f} missing");
    }
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("fitted.report.json")).unwrap())
            .unwrap();
    let p = &report["parameters"][0];
    let v = p["value"].as_f64().unwrap();
    assert!((v / 1.38e-4 - 1.0).abs() < 0.02, "fitted {v}: {md}");
    assert_eq!(p["identifiable"], true, "{md}");
    // The fitted file is a parameter file: eval runs on it, and on plants drawn from the
    // report's ranges (the draws differ from seed to seed and repeat with the seed).
    let fitted = excavator_env::PlantParams::from_file(&out).unwrap();
    assert_eq!(fitted.hydraulics.valves[1].meter_in_area_m2, v);
    let eval = |extra: &[&str]| {
        let mut a = vec![
            "eval",
            "--controller",
            "tdc",
            "--incline",
            "0",
            "--json",
            "--params",
            s(&out),
        ];
        a.extend_from_slice(extra);
        let j: serde_json::Value = serde_json::from_str(&ok(&run(&a))).unwrap();
        j.as_array()
            .unwrap()
            .iter()
            .map(|r| r["rms_vertical_error_cm"].as_f64().unwrap())
            .collect::<Vec<f64>>()
    };
    assert_eq!(eval(&[]).len(), 1);
    let rep = d.join("fitted.report.json");
    let a = eval(&[
        "--seeds",
        "2",
        "--randomize-from",
        s(&rep),
        "--randomize-scale",
        "50",
    ]);
    let b = eval(&[
        "--seeds",
        "2",
        "--randomize-from",
        s(&rep),
        "--randomize-scale",
        "50",
    ]);
    assert_eq!(a, b);
    assert_ne!(a[0], a[1]);
    // A scenario's `plant` takes the fitted file's contents (JSON).
    let json_out = d.join("fitted.json");
    ok(&run(&[
        "identify",
        "--log",
        s(&log),
        "--free",
        "hydraulics.valves.arm.meter_in_area_m2",
        "--out",
        s(&json_out),
        "--quiet",
        "--patience",
        "1",
    ]));
    let plant = std::fs::read_to_string(&json_out).unwrap();
    let sc = d.join("scenario.json");
    std::fs::write(&sc, format!("{{\"plant\": {plant}}}")).unwrap();
    let scenario = excavator_env::task::Scenario::from_file(&sc).unwrap();
    assert_eq!(
        scenario.plant,
        excavator_env::PlantParams::from_file(&json_out).unwrap()
    );
}

/// A log that runs into the end stops (the recipe with no margin, 60 s,
/// on a plant whose arm is 20 % faster than the base the recipe was kept in range on:
/// the arm and the bucket past their upper stops by more than the old 1 deg tolerance) is
/// read, its contacts are left out up to the next rest point and listed in the report,
/// and the two perturbed parameters come back within 5 %. `--end-stops fit` lists them as
/// fitted.
#[test]
fn identify_reads_a_log_into_the_end_stops_leaves_them_out_and_recovers_the_plant() {
    let d = dir();
    let exc = d.join("exc.csv");
    ok(&run(&[
        "excite",
        "--out",
        s(&exc),
        "--duration",
        "60",
        "--margin",
        "0",
        "--amplitude",
        "1",
        "--seed",
        "0",
    ]));
    // The arm's meter-in area x1.2 and the EPPR time constant x1.25.
    let hidden = hidden_plant(&d, r#""pilot": {"eppr_time_constant_s": 0.05625}, "#);
    let log = simulate_log(&d, &exc, &hidden, "60");
    // The log is past the stops, by more than the reader's tolerance of before.
    let base = excavator_env::PlantParams::default();
    let range = excavator_identify::log::Limits::of(&base)
        .unwrap()
        .joint_range_rad;
    let text = std::fs::read_to_string(&log).unwrap();
    let head: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let col = |c: &str| head.iter().position(|h| *h == c).unwrap();
    let max = |c: &str| {
        text.lines()
            .skip(1)
            .map(|l| l.split(',').nth(col(c)).unwrap().parse::<f64>().unwrap())
            .fold(f64::NEG_INFINITY, f64::max)
    };
    for (j, c) in [(1, "q_arm_deg"), (2, "q_bucket_deg")] {
        let past = max(c) - range[j][1].to_degrees();
        assert!(past > 1.0, "{c}: {past} deg past its stop");
    }
    let out = d.join("fitted.toml");
    let md = ok(&run(&[
        "identify",
        "--log",
        s(&log),
        "--free",
        "hydraulics.valves.arm.meter_in_area_m2",
        "pilot.eppr_time_constant_s",
        "--out",
        s(&out),
        "--quiet",
    ]));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("fitted.report.json")).unwrap())
            .unwrap();
    for (p, want) in report["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .zip([1.38e-4, 0.05625])
    {
        let v = p["value"].as_f64().unwrap();
        assert!(
            (v / want - 1.0).abs() < 0.05 && p["identifiable"] == true,
            "{}: fitted {v}, true {want}\n{md}",
            p["path"]
        );
    }
    // The report says which contacts and what became of them: each joint at its stop,
    // the span of the log left out around it (in no segment).
    let stops = report["stops"].as_array().unwrap();
    let says = |what: &str| {
        stops
            .iter()
            .any(|c| c["joints"].as_str().unwrap().contains(what))
    };
    assert!(
        says("arm at its upper stop") && says("bucket at its upper stop"),
        "{md}"
    );
    for c in stops {
        let t = c["t_s"].as_array().unwrap();
        let left = c["left_out_s"].as_array().unwrap();
        assert!(
            left[0].as_f64() <= t[0].as_f64() && left[1].as_f64() >= t[1].as_f64(),
            "{c}"
        );
        assert!(c["why"].as_str().unwrap().starts_with("left out"), "{c}");
    }
    assert!(
        md.contains("End stops: ") && md.contains("left out of the segments"),
        "{md}"
    );
    // Fitted through them instead (`--patience 1`: the listing, not the fit, is checked).
    let md = ok(&run(&[
        "identify",
        "--log",
        s(&log),
        "--free",
        "hydraulics.valves.arm.meter_in_area_m2",
        "--out",
        s(&d.join("through.toml")),
        "--quiet",
        "--patience",
        "1",
        "--end-stops",
        "fit",
    ]));
    assert!(
        md.contains("fitted through with the plant's end-stop model"),
        "{md}"
    );
    let through: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("through.report.json")).unwrap())
            .unwrap();
    let listed = through["stops"].as_array().unwrap();
    assert_eq!(listed.len(), stops.len());
    assert!(listed
        .iter()
        .all(|c| c["left_out_s"].is_null() && c["why"].as_str().unwrap().contains("fitted")));
}

#[test]
fn bad_logs_get_an_error_naming_row_and_column_and_write_nothing() {
    let d = dir();
    let head = "t,u_boom,u_arm,u_bucket,q_boom_deg,q_arm_deg,q_bucket_deg";
    let good = "0,0,0,0,20,60,50\n0.01,0,0,0,20,60,50\n";
    for (name, text, want) in [
        (
            "missing",
            "t,u_boom,u_arm,q_boom_deg,q_arm_deg,q_bucket_deg\n0,0,0,20,60,50\n".to_string(),
            "missing column `u_bucket`",
        ),
        (
            "time",
            format!("{head}\n{good}0.005,0,0,0,20,60,50\n"),
            "row 4, column t",
        ),
        (
            "nan",
            format!("{head}\n{good}0.02,0,0,0,NaN,60,50\n"),
            "row 4, column q_boom_deg: NaN is not finite",
        ),
        (
            "range",
            format!("{head}\n{good}0.02,0,0,0,20,60,200\n"),
            "row 4, column q_bucket_deg: 200 is outside",
        ),
    ] {
        let log = d.join(format!("{name}.csv"));
        std::fs::write(&log, text).unwrap();
        let out = d.join(format!("{name}.toml"));
        let o = run(&[
            "identify",
            "--log",
            s(&log),
            "--free",
            "hydraulics.bulk_modulus_pa",
            "--out",
            s(&out),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(want), "{name}: {err}");
        let written: Vec<_> = std::fs::read_dir(&d)
            .unwrap()
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|f| f.starts_with(&format!("{name}.")) && f != &format!("{name}.csv"))
            .collect();
        assert!(written.is_empty(), "{name}: wrote {written:?}");
    }
    // A free path that does not exist, and bounds out of the declared range, likewise.
    let log = d.join("ok.csv");
    std::fs::write(&log, format!("{head}\n{good}")).unwrap();
    for (free, want) in [
        ("hydraulics.bulk_modulus", "no field `bulk_modulus`"),
        (
            "hydraulics.bulk_modulus_pa=-1:1e9",
            "hydraulics.bulk_modulus_pa",
        ),
    ] {
        let out = d.join("ok.toml");
        let o = run(&[
            "identify",
            "--log",
            s(&log),
            "--free",
            free,
            "--out",
            s(&out),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(want), "{free}: {err}");
        assert!(!out.exists());
    }
}
