//! The two circuits against the class's open-loop figures: stop-to-stop cycle times
//! (production: Caterpillar 323F cylinder-speed check and Hyundai R300LC-9S performance
//! test, the class's bands; paper circuit: flow-limited by one pump), the pump rest
//! state after motion, and the selection of the circuit from a parameter file.

use excavator_env::open_loop::cycle_time;
use excavator_env::params::{CircuitVariant, ARM, BOOM, BUCKET, LINK_NAMES};
use excavator_env::{Plant, PlantParams};

fn params(variant: CircuitVariant) -> PlantParams {
    let mut p = PlantParams::default();
    p.hydraulics.circuit = variant;
    p
}

/// Cycle-time bands of a 20-23 t machine, s: (link, extend, min, max). Upper ends are the
/// service limits (CAT 323F: boom up 4.7, boom down 2.7, arm in 4.8, arm out 3.8), lower
/// ends below the fastest published (boom up 3.1, boom down 1.8, arm in 3.2, arm out
/// 2.5, curl 2.4-3.8, dump 2.0-2.4).
const CLASS_BANDS: [(usize, bool, f64, f64); 6] = [
    (BOOM, true, 2.5, 4.7),
    (BOOM, false, 1.5, 2.7),
    (ARM, true, 2.5, 4.8),
    (ARM, false, 2.0, 3.8),
    (BUCKET, true, 2.0, 5.0),
    (BUCKET, false, 1.5, 3.0),
];

#[test]
fn production_cycle_times_are_the_class_s() {
    let p = PlantParams::default();
    for (link, extend, lo, hi) in CLASS_BANDS {
        let t = cycle_time(&p, link, extend).unwrap();
        let what = format!(
            "{} {}",
            LINK_NAMES[link],
            if extend { "extend" } else { "retract" }
        );
        eprintln!("production: {what} stop to stop {t:.2} s (class {lo}-{hi} s)");
        assert!(
            (lo..=hi).contains(&t),
            "{what}: {t:.2} s outside {lo}-{hi} s"
        );
    }
}

#[test]
fn paper_circuit_cycle_times_are_flow_limited() {
    // Paper circuit: every motion is fed by one pump. Boom up and arm in (the big head
    // sides) cannot be faster than one pump's flow fills them, and the production
    // circuit's confluence makes them at least 1.5x faster; the other motions are the
    // same one-pump motions in both circuits, within 10 %.
    let paper = params(CircuitVariant::Paper);
    let production = PlantParams::default();
    for link in [BOOM, ARM, BUCKET] {
        for extend in [true, false] {
            let t = cycle_time(&paper, link, extend).unwrap();
            let t_prod = cycle_time(&production, link, extend).unwrap();
            let cyl = paper.actuators.cylinders()[link];
            let area = if extend {
                cyl.head_area()
            } else {
                cyl.rod_area()
            };
            let one_pump = 0.99 * cyl.stroke_m * area / paper.hydraulics.pump_max_flow_m3ps;
            let what = format!(
                "{} {}",
                LINK_NAMES[link],
                if extend { "extend" } else { "retract" }
            );
            eprintln!("paper circuit: {what} stop to stop {t:.2} s (one pump's flow {one_pump:.2} s; production {t_prod:.2} s)");
            if extend && link != BUCKET {
                assert!(
                    t >= one_pump,
                    "{what}: {t:.2} s faster than one pump's flow ({one_pump:.2} s)"
                );
                assert!(
                    t >= 1.5 * t_prod,
                    "{what}: paper {t:.2} s vs production {t_prod:.2} s"
                );
            } else if link != BOOM || extend {
                // (Boom down regenerates in production only.)
                assert!(
                    (t / t_prod - 1.0).abs() < 0.10,
                    "{what}: paper {t:.2} s vs production {t_prod:.2} s"
                );
            }
        }
    }
}

/// Runs `seconds` of the command `u` (a function of time).
fn drive(plant: &mut Plant, seconds: f64, u: impl Fn(f64) -> [f64; 3]) {
    let n = (seconds / plant.control_period()).round() as usize;
    for _ in 0..n {
        let t = plant.state().time_s;
        plant.step(&u(t)).unwrap();
    }
}

#[test]
fn pumps_come_back_to_their_rest_pressure_after_any_motion() {
    // One rest state whatever the history (after any motion the pumps rested at
    // 31.5 bar instead of the 18.9 bar at reset): after each of these motions, 10 s with
    // every command at zero bring both pumps within 1 bar of their pressure at reset.
    type Motion = (&'static str, f64, fn(f64) -> [f64; 3]);
    let motions: [Motion; 5] = [
        ("full boom up", 2.0, |_| [1.0, 0.0, 0.0]),
        ("arm in to the end stop", 8.0, |_| [0.0, 1.0, 0.0]),
        (
            "all three at full, released at full pump stroke",
            1.0,
            |_| [1.0, -1.0, 1.0],
        ),
        ("sines on all valves", 6.0, |t| {
            [
                0.9 * (2.0 * t).sin(),
                0.8 * (3.0 * t).cos(),
                0.7 * (1.3 * t).sin(),
            ]
        }),
        ("small commands at the edge of the dead zone", 4.0, |t| {
            [0.35 * (5.0 * t).sin(), 0.4, -0.33]
        }),
    ];
    for variant in [CircuitVariant::Production, CircuitVariant::Paper] {
        let rest = Plant::new(params(variant)).unwrap().state().hyd.p_pump;
        for (name, seconds, u) in motions {
            let mut plant = Plant::new(params(variant)).unwrap();
            drive(&mut plant, seconds, u);
            drive(&mut plant, 10.0, |_| [0.0; 3]);
            let p = plant.state().hyd.p_pump;
            eprintln!("{variant:?}, {name}: pumps at {:.2} / {:.2} bar 10 s after, {:.2} / {:.2} bar at reset", p[0] * 1e-5, p[1] * 1e-5, rest[0] * 1e-5, rest[1] * 1e-5);
            for j in 0..2 {
                assert!(
                    (p[j] - rest[j]).abs() < 1e5,
                    "{variant:?}, {name}: pump {} at {:.2} bar vs {:.2} bar at reset",
                    j + 1,
                    p[j] * 1e-5,
                    rest[j] * 1e-5
                );
            }
        }
    }
}

#[test]
fn the_circuit_is_selected_by_a_parameter_file() {
    let dir = std::env::temp_dir().join(format!("excavator-circuit-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let toml = dir.join("paper.toml");
    std::fs::write(&toml, "[hydraulics]\ncircuit = \"paper\"\n").unwrap();
    assert_eq!(
        PlantParams::from_file(&toml).unwrap().hydraulics.circuit,
        CircuitVariant::Paper
    );
    let json = dir.join("production.json");
    std::fs::write(&json, r#"{"hydraulics": {"circuit": "production"}}"#).unwrap();
    assert_eq!(
        PlantParams::from_file(&json).unwrap().hydraulics.circuit,
        CircuitVariant::Production
    );
    assert_eq!(
        PlantParams::default().hydraulics.circuit,
        CircuitVariant::Production
    );
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[hydraulics]\ncircuit = \"fig18\"\n").unwrap();
    let err = PlantParams::from_file(&bad).unwrap_err().to_string();
    assert!(err.contains("circuit") || err.contains("fig18"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}
