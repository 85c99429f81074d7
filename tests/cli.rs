//! The `excavator` binary: the simulate contract, determinism, bad input, bench output.

use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_excavator"))
}

/// A path in a folder of the calling test's own: libtest names each test's thread after
/// the test, and tests run in parallel, so no two tests share a file.
fn tmp(name: &str) -> PathBuf {
    let test = std::thread::current()
        .name()
        .unwrap_or("main")
        .replace("::", "-");
    let d = std::env::temp_dir()
        .join(format!("excavator-cli-{}", std::process::id()))
        .join(test);
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn write(path: &Path, text: &str) -> PathBuf {
    std::fs::write(path, text).unwrap();
    path.to_path_buf()
}

const COMMANDS: &str =
    "t,u_boom,u_arm,u_bucket\n0,0,0,0\n0.2,1,0,-0.5\n0.7,-1,1,1\n1.2,0.4,-0.8,0\n";

fn simulate(extra: &[&str], out: &Path) -> std::process::Output {
    let cmds = write(&tmp("cmds.csv"), COMMANDS);
    bin()
        .arg("simulate")
        .arg("--commands")
        .arg(&cmds)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

#[test]
fn simulate_writes_the_contract_header_and_one_row_per_period() {
    let out = tmp("a.csv");
    let r = simulate(&["--duration", "1.5", "--posture", "10,70,40"], &out);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    assert!(header.starts_with("t,q_boom_deg,q_arm_deg,q_bucket_deg,l_boom_m,l_arm_m,l_bucket_m,p_pump1_pa,p_pump2_pa,tip_x_m,tip_y_m"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 151);
    for (k, r) in rows.iter().enumerate() {
        assert!((r[0] - k as f64 * 0.01).abs() < 1e-9);
        assert!(r.iter().all(|v| v.is_finite()));
    }
    // The posture flag sets the start; a positive boom command then raises the boom.
    assert!(
        (rows[0][1] - 10.0).abs() < 1e-9
            && (rows[0][2] - 70.0).abs() < 1e-9
            && (rows[0][3] - 40.0).abs() < 1e-9
    );
    assert!(
        rows[70][1] > rows[20][1] + 1.0,
        "boom up between 0.2 and 0.7 s"
    );
    // The command columns follow the schedule (piecewise constant from each t).
    assert_eq!(rows[19][11], 0.0);
    assert_eq!(rows[20][11], 1.0);
    assert_eq!(rows[70][11], -1.0);
}

#[test]
fn same_inputs_give_byte_identical_csv() {
    // With sensor noise on, so the seeded RNG is exercised too.
    let params = write(&tmp("noise.toml"), "[sensors]\nangle_noise_rad = 0.001\n");
    let a = tmp("d1.csv");
    let b = tmp("d2.csv");
    let c = tmp("d3.csv");
    let p = params.to_str().unwrap();
    assert!(simulate(&["--params", p, "--seed", "5"], &a)
        .status
        .success());
    assert!(simulate(&["--params", p, "--seed", "5"], &b)
        .status
        .success());
    assert!(simulate(&["--params", p, "--seed", "6"], &c)
        .status
        .success());
    let (a, b, c) = (
        std::fs::read(a).unwrap(),
        std::fs::read(b).unwrap(),
        std::fs::read(c).unwrap(),
    );
    assert_eq!(a, b, "same seed and inputs must give identical bytes");
    assert_ne!(a, c, "another seed must change the noisy measurements");
}

#[test]
fn bad_input_fails_with_a_clear_message() {
    let out = tmp("bad.csv");
    let cases: Vec<(String, &str)> = vec![
        ("t,u_boom,u_arm,u_bucket\n0,NaN,0,0\n".into(), "not finite"),
        (
            "t,u_boom,u_arm,u_bucket\n0,0,1.5,0\n".into(),
            "line 2: command for arm is 1.5, outside [-1, 1]",
        ),
        ("t,u_boom,u_arm,u_bucket\n0,0,x,0\n".into(), "line 2"),
        ("t,boom,arm,bucket\n0,0,0,0\n".into(), "header"),
        (
            "t,u_boom,u_arm,u_bucket\n1,0,0,0\n0.5,0,0,0\n".into(),
            "non-decreasing",
        ),
    ];
    for (text, needle) in cases {
        let cmds = write(&tmp("badcmds.csv"), &text);
        let r = bin()
            .args(["simulate", "--commands"])
            .arg(&cmds)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(!r.status.success(), "{text:?} must fail");
        assert!(
            err.contains(needle),
            "{text:?}: stderr `{err}` lacks `{needle}`"
        );
    }
    for (params, needle) in [
        ("[mechanics.boom]\nlength_m = 5.68\nmass_kg = -10.0\ncom_m = [2.6, 0.3]\ninertia_kgm2 = 3000.0\n", "mechanics.boom.mass_kg"),
        ("[actuators.boom]\ncount = 2\nbore_m = 0.0\nrod_m = 0.085\nstroke_m = 1.26\nretracted_length_m = 1.83\nhead_dead_volume_m3 = 0.0026\nrod_dead_volume_m3 = 0.0023\ncoulomb_friction_n = 4000.0\nstatic_friction_n = 6000.0\nstribeck_velocity_mps = 0.01\nviscous_friction_nspm = 200000.0\n", "actuators.boom.bore_m"),
        ("[hydraulics]\nbulk_modulus = 1e9\n", "bulk_modulus"),
        ("[hydraulics\n", "malformed"),
    ] {
        let p = write(&tmp("bad.toml"), params);
        let r = simulate(&["--params", p.to_str().unwrap()], &out);
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(!r.status.success());
        assert!(err.contains(needle), "stderr `{err}` lacks `{needle}`");
    }
    let r = simulate(&["--posture", "95,60,50"], &out);
    assert!(!r.status.success());
    assert!(String::from_utf8_lossy(&r.stderr).contains("boom angle 95"));
}

#[test]
fn bench_plant_prints_json() {
    let r = bin()
        .args(["bench", "plant", "--json", "--seconds", "2"])
        .output()
        .unwrap();
    assert!(r.status.success());
    let v: serde_json::Value =
        serde_json::from_slice(&r.stdout).expect("stdout is one JSON object");
    assert!(v["steps_per_second"].as_f64().unwrap() > 0.0);
    assert_eq!(v["steps"].as_u64().unwrap(), 200);
    assert!(v["substeps"].as_u64().unwrap() >= 1);
}

#[test]
fn reference_writes_one_row_per_period_on_a_straight_line() {
    let out = tmp("ref.csv");
    let r = bin()
        .args(["reference", "--incline", "-30", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    assert!(lines.next().unwrap().starts_with(
        "t,tip_x_m,tip_y_m,q_boom_deg,q_arm_deg,q_bucket_deg,l_boom_m,l_arm_m,l_bucket_m"
    ));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(
        rows.len(),
        901,
        "8 s motion + 1 s settle at 10 ms, both ends included"
    );
    // Straight at -30 deg: every tip on the line through the first one.
    let (x0, y0) = (rows[0][1], rows[0][2]);
    let a = (-30f64).to_radians();
    for r in &rows {
        let off = -(r[1] - x0) * a.sin() + (r[2] - y0) * a.cos();
        assert!(off.abs() < 1e-9);
    }
    let travelled = ((rows[800][1] - x0).powi(2) + (rows[800][2] - y0).powi(2)).sqrt();
    assert!((travelled - 4.0).abs() < 1e-9);
}

#[test]
fn reference_rejects_infeasible_lines_and_unknown_presets() {
    let out = tmp("ref-bad.csv");
    let r = bin()
        .args(["reference", "--incline", "60", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(!r.status.success());
    assert!(String::from_utf8_lossy(&r.stderr).contains("incline_deg"));
    let scen = write(
        &tmp("far.toml"),
        "[line]\nincline_deg = 0.0\nstart_m = [11.0, -1.95]\n",
    );
    let r = bin()
        .args(["reference", "--out"])
        .arg(&out)
        .arg("--scenario")
        .arg(&scen)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success());
    assert!(err.contains("infeasible at point 0"), "{err}");
    let r = bin()
        .args(["reference", "--out"])
        .arg(&out)
        .args(["--scenario", "gravel-99"])
        .output()
        .unwrap();
    assert!(!r.status.success());
    assert!(String::from_utf8_lossy(&r.stderr).contains("unknown scenario preset"));
}

#[test]
fn bench_episode_prints_json() {
    let r = bin()
        .args(["bench", "episode", "--json", "--seconds", "2"])
        .output()
        .unwrap();
    assert!(r.status.success());
    let v: serde_json::Value =
        serde_json::from_slice(&r.stdout).expect("stdout is one JSON object");
    assert_eq!(v["steps"].as_u64().unwrap(), 200);
    assert!(v["steps_per_second"].as_f64().unwrap() > 0.0);
}

#[test]
fn the_example_scenario_file_parses_and_runs() {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/scenarios/gravel_p30_payload.toml");
    let out = tmp("ref-example.csv");
    let r = bin()
        .args(["reference", "--out"])
        .arg(&out)
        .arg("--scenario")
        .arg(&path)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let r = bin()
        .args(["bench", "episode", "--json", "--seconds", "1", "--scenario"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
}

#[test]
fn eval_prints_json_for_the_default_grid_and_rejects_bad_input() {
    let r = bin().args(["eval", "--json"]).output().unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let v: serde_json::Value =
        serde_json::from_slice(&r.stdout).expect("stdout is one JSON array and nothing else");
    let runs = v.as_array().unwrap();
    assert_eq!(
        runs.len(),
        12,
        "TDC, PDSS, ISS x 3 inclines free, ISS x 3 gravel"
    );
    for run in runs {
        for key in [
            "controller",
            "incline_deg",
            "contact",
            "seed",
            "max_abs_vertical_error_cm",
            "rms_vertical_error_cm",
            "mean_vertical_error_cm",
            "max_abs_joint_error_deg",
            "psd_dc",
        ] {
            assert!(run.get(key).is_some(), "missing {key}");
        }
        assert_eq!(run["max_abs_joint_error_deg"].as_array().unwrap().len(), 3);
    }
    assert_eq!(runs.iter().filter(|r| r["contact"] == true).count(), 3);
    // Bad input: unknown controller, infeasible scenario, malformed config.
    let r = bin()
        .args(["eval", "--controller", "lqr"])
        .output()
        .unwrap();
    assert!(!r.status.success());
    assert!(String::from_utf8_lossy(&r.stderr).contains("unknown controller `lqr`"));
    let scen = write(&tmp("eval-far.toml"), "[line]\nstart_m = [11.0, -1.95]\n");
    let r = bin()
        .args(["eval", "--scenario"])
        .arg(&scen)
        .output()
        .unwrap();
    assert!(!r.status.success());
    assert!(String::from_utf8_lossy(&r.stderr).contains("infeasible"));
    let cfg = write(
        &tmp("bad-gains.toml"),
        "[gains]\nm_bar = [0.0, 0.008, 0.008]\n",
    );
    let r = bin().args(["eval", "--config"]).arg(&cfg).output().unwrap();
    assert!(!r.status.success());
    assert!(String::from_utf8_lossy(&r.stderr).contains("gains.m_bar[0]"));
    let cfg = write(&tmp("bad-gains2.toml"), "[gains]\nmbar = 1\n");
    let r = bin().args(["eval", "--config"]).arg(&cfg).output().unwrap();
    assert!(!r.status.success());
    assert!(String::from_utf8_lossy(&r.stderr).contains("mbar"));
}

#[test]
fn eval_out_writes_csv_and_plots() {
    let dir = tmp("eval-out");
    let r = bin()
        .args([
            "eval",
            "--controller",
            "tdcsa-iss",
            "--incline",
            "0",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    for f in [
        "summary.json",
        "summary.txt",
        "tdcsa-iss_free-0_seed0.csv",
        "errors_free-0.svg",
        "psd.svg",
        "bode.svg",
    ] {
        let p = dir.join(f);
        assert!(
            p.exists() && std::fs::metadata(&p).unwrap().len() > 100,
            "{f}"
        );
    }
    let csv = std::fs::read_to_string(dir.join("tdcsa-iss_free-0_seed0.csv")).unwrap();
    assert_eq!(csv.lines().count(), 901);
}

#[test]
fn eval_seeds_run_randomised_plants() {
    let r = bin()
        .args([
            "eval",
            "--controller",
            "tdcsa-iss",
            "--incline",
            "0",
            "--seeds",
            "2",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let v: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    let runs = v.as_array().unwrap();
    assert_eq!(runs.len(), 2);
    assert_eq!(runs[0]["seed"], 1);
    assert_eq!(runs[1]["seed"], 2);
    assert_ne!(
        runs[0]["rms_vertical_error_cm"], runs[1]["rms_vertical_error_cm"],
        "randomised plants differ"
    );
}

#[test]
fn bench_serve_prints_json() {
    let r = bin()
        .args(["bench", "serve", "--json", "--queries", "200"])
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let v: serde_json::Value = serde_json::from_slice(&r.stdout).expect("one JSON object");
    assert!(v["bare_rtt_median_s"].as_f64().unwrap() > 0.0);
    assert!(v["step_rtt_median_s"].as_f64().unwrap() > 0.0);
    let sessions: Vec<u64> = v["batches"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b["sessions"].as_u64().unwrap())
        .collect();
    assert_eq!(sessions, [1, 16, 64, 256]);
}

#[test]
fn simulate_writes_no_field_wider_than_24_characters() {
    // Motion, then a 60 s hold: the decaying pilot and spool states once went subnormal
    // about 32 s after release and were printed as ~330-character decimals.
    let cmds = write(
        &tmp("hold.csv"),
        "t,u_boom,u_arm,u_bucket\n0,1,-1,1\n1,0,0,0\n",
    );
    let out = tmp("hold-out.csv");
    let r = bin()
        .arg("simulate")
        .arg("--commands")
        .arg(&cmds)
        .arg("--out")
        .arg(&out)
        .args(["--duration", "60"])
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let text = std::fs::read_to_string(&out).unwrap();
    let widest = text
        .lines()
        .skip(1)
        .flat_map(|l| l.split(','))
        .map(str::len)
        .max()
        .unwrap();
    assert!(widest <= 24, "widest field {widest} characters");
    for l in text.lines().skip(1) {
        assert!(l.split(',').all(|v| v.parse::<f64>().is_ok()), "{l}");
    }
}
