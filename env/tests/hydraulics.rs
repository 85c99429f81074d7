//! The hydraulic plant against the paper and spec-sheet figures, in both circuits
//! (production and the paper's Fig. 18): hold drift, dead zone, start lag, speed,
//! reliefs, flow sharing, pump rest state.

use excavator_env::params::{
    CircuitVariant, SoilParams, ARM, BOOM, BUCKET, LINK_NAMES, PUMP_OF_LINK,
};
use excavator_env::{Plant, PlantParams};

const VARIANTS: [CircuitVariant; 2] = [CircuitVariant::Production, CircuitVariant::Paper];

/// Default parameters with the given circuit.
fn params(variant: CircuitVariant) -> PlantParams {
    let mut p = PlantParams::default();
    p.hydraulics.circuit = variant;
    p
}

/// Runs `seconds` with a constant command; returns piston displacement and joint angle
/// (deg) per step, with the pump pressures.
struct Trace {
    t: Vec<f64>,
    l: Vec<[f64; 3]>,
    q_deg: Vec<[f64; 3]>,
    p_pump: Vec<[f64; 2]>,
}

fn run(plant: &mut Plant, u: [f64; 3], seconds: f64) -> Trace {
    let n = (seconds / plant.control_period()).round() as usize;
    let mut tr = Trace {
        t: vec![],
        l: vec![],
        q_deg: vec![],
        p_pump: vec![],
    };
    for _ in 0..n {
        plant.step(&u).unwrap();
        let s = plant.state();
        tr.t.push(s.time_s);
        tr.l.push(plant.outputs(&u).piston);
        tr.q_deg.push(s.mech.q.map(f64::to_degrees));
        tr.p_pump.push(s.hyd.p_pump);
    }
    tr
}

fn pistons(plant: &Plant) -> [f64; 3] {
    plant.outputs(&[0.0; 3]).piston
}

#[test]
fn hold_drift_is_within_spec_over_5_minutes() {
    // u = 0 with pumps running: spool leakage only, through the holding valves' closed
    // seats where they are fitted (boom head and arm rod, production circuit). Spec
    // (R300LC-9S): boom and arm cylinders < 10 mm per 5 min (bucket < 40 mm, engine off).
    let mut unguarded = params(CircuitVariant::Production);
    unguarded.hydraulics.holding.boom.enabled = false;
    unguarded.hydraulics.holding.arm.enabled = false;
    let mut boom_drift = Vec::new();
    let cases = VARIANTS
        .map(|v| (format!("{v:?}"), params(v)))
        .into_iter()
        .chain([("Production without holding valves".to_string(), unguarded)]);
    for (variant, p) in cases {
        let guarded =
            p.hydraulics.circuit == CircuitVariant::Production && p.hydraulics.holding.boom.enabled;
        let mut plant = Plant::new(p).unwrap();
        let l0 = pistons(&plant);
        let p0 = plant.state().hyd.p_head[BOOM];
        let tr = run(&mut plant, [0.0; 3], 300.0);
        let l1 = tr.l.last().unwrap();
        let p1 = plant.state().hyd.p_head[BOOM];
        for i in 0..3 {
            let drift = (l1[i] - l0[i]).abs();
            eprintln!(
                "{variant}: {} drift over 5 min: {:.2} mm",
                LINK_NAMES[i],
                drift * 1e3
            );
            assert!(
                drift < 0.010,
                "{variant}: {} drifted {:.2} mm in 5 min",
                LINK_NAMES[i],
                drift * 1e3
            );
        }
        // And it is a real leak, not a frozen model: without a holding valve the loaded
        // boom creeps down; with one its sealed head side still loses pressure through
        // the seat (the seal friction holds the piston meanwhile).
        if guarded {
            eprintln!(
                "{variant}: boom head {:.4} -> {:.4} MPa in 5 min behind the holding valve",
                p0 * 1e-6,
                p1 * 1e-6
            );
            assert!(p1 < p0, "{variant}: the sealed boom head must still leak");
        } else {
            assert!(
                l1[BOOM] < l0[BOOM],
                "{variant}: the gravity-loaded boom must creep down by leakage"
            );
        }
        boom_drift.push(l0[BOOM] - l1[BOOM]);
    }
    // The holding valve is what holds: the production boom drifts less with it.
    assert!(
        boom_drift[0] < boom_drift[2],
        "boom drift with holding valves {:.4} mm, without {:.4} mm",
        boom_drift[0] * 1e3,
        boom_drift[2] * 1e3
    );
}

#[test]
fn dead_zone_blocks_commands_inside_the_overlap() {
    for variant in VARIANTS {
        let overlap = params(variant).hydraulics.valves[BOOM].overlap;
        for link in [BOOM, ARM, BUCKET] {
            for sign in [1.0, -1.0] {
                let mut plant = Plant::new(params(variant)).unwrap();
                let l0 = pistons(&plant);
                let mut u = [0.0; 3];
                u[link] = sign * (overlap - 0.03);
                let tr = run(&mut plant, u, 2.0);
                let moved = (tr.l.last().unwrap()[link] - l0[link]).abs();
                assert!(
                    moved < 1e-3,
                    "{variant:?}: {} u={:+.2}: moved {:.3} mm inside the overlap",
                    LINK_NAMES[link],
                    u[link],
                    moved * 1e3
                );

                let mut plant = Plant::new(params(variant)).unwrap();
                u[link] = sign * (overlap + 0.07);
                let tr = run(&mut plant, u, 2.0);
                let moved = tr.l.last().unwrap()[link] - l0[link];
                eprintln!(
                    "{variant:?}: {} u={:+.2}: {:.1} mm in 2 s",
                    LINK_NAMES[link],
                    u[link],
                    moved * 1e3
                );
                assert!(
                    moved * sign > 3e-3,
                    "{variant:?}: {} u={:+.2}: moved only {:.3} mm just outside the overlap",
                    LINK_NAMES[link],
                    u[link],
                    moved * 1e3
                );
            }
        }
    }
}

#[test]
fn boom_start_lag_matches_the_paper() {
    // Paper, Fig. 5: at full boom-up input the boom does not move until ~0.13 s, when the
    // pump pressure exceeds the head pressure; the pump pressure rises first.
    // 0.10-0.16 s in both circuits.
    for variant in VARIANTS {
        let mut plant = Plant::new(params(variant)).unwrap();
        let q0 = plant.state().mech.q[BOOM].to_degrees();
        let p0 = plant.state().hyd.p_pump[0];
        let tr = run(&mut plant, [1.0, 0.0, 0.0], 1.0);
        let k_move = tr
            .q_deg
            .iter()
            .position(|q| q[BOOM] - q0 > 0.05)
            .expect("boom must move");
        let t_move = tr.t[k_move];
        let k_press = tr
            .p_pump
            .iter()
            .position(|p| p[0] - p0 > 5e5)
            .expect("pump 1 pressure must rise");
        eprintln!(
            "{variant:?}: boom start lag {:.3} s, pump 1 pressure up 5 bar at {:.3} s",
            t_move, tr.t[k_press]
        );
        assert!(
            (0.10..=0.16).contains(&t_move),
            "{variant:?}: start lag {t_move} s outside 0.10-0.16 s"
        );
        assert!(
            tr.t[k_press] < t_move,
            "{variant:?}: pump pressure must rise before the boom moves"
        );
        // Once moving, the pump pressure exceeds the head pressure it lifts against.
        let p_head0 = Plant::new(params(variant)).unwrap().state().hyd.p_head[BOOM];
        assert!(
            tr.p_pump[k_move][0] > p_head0,
            "{variant:?}: pump pressure must exceed the holding head pressure when motion starts"
        );
    }
}

#[test]
fn boom_rises_like_fig5_in_the_first_second() {
    // Paper Fig. 5: about 94 -> 106 deg (12 deg) within 1 s of a full boom-up step, on
    // the paper's circuit (boom on pump 1 alone). The production circuit's boom up takes
    // both pumps: once at speed (0.6-1.0 s) its pistons extend about twice as fast
    // (twice the flow; within 10 %, for the different pressures, line losses and oil
    // compression at the two speeds).
    let rise = |variant| {
        let mut plant = Plant::new(params(variant)).unwrap();
        let q0 = plant.state().mech.q[BOOM].to_degrees();
        let tr = run(&mut plant, [1.0, 0.0, 0.0], 1.0);
        (tr.q_deg[99][BOOM] - q0, tr.l[99][BOOM] - tr.l[59][BOOM])
    };
    let (paper, paper_moving) = rise(CircuitVariant::Paper);
    let (production, production_moving) = rise(CircuitVariant::Production);
    eprintln!(
        "boom rise in the first second: paper circuit {paper:.2} deg ({:.0} mm of piston in 0.6-1.0 s), production {production:.2} deg ({:.0} mm)",
        paper_moving * 1e3,
        production_moving * 1e3
    );
    assert!(
        (5.0..=14.0).contains(&paper),
        "paper circuit: boom rose {paper:.2} deg in 1 s"
    );
    let ratio = production_moving / paper_moving;
    assert!(
        (1.8..=2.2).contains(&ratio),
        "production {production_moving:.3} m vs paper {paper_moving:.3} m in 0.6-1.0 s"
    );
}

/// Full-stroke time between 5 % and 95 % of the stroke at |u| = 1, and the time one
/// pump's flow needs for it (0.9 stroke x area / Q_pump).
fn stroke_time(variant: CircuitVariant, link: usize, extend: bool, gravity: bool) -> (f64, f64) {
    let mut params = params(variant);
    if !gravity {
        params.mechanics.gravity_mps2 = 0.0;
        // Without gravity nothing holds a free base on the ground: the end stop's kick
        // would send the machine off its tracks. The base is fixed here.
        params.switches.base_pitch = false;
    }
    let mut plant = Plant::new(params.clone()).unwrap();
    let stroke = plant.linkage().stroke(link);
    let mut posture = Plant::DEFAULT_POSTURE_DEG.map(f64::to_radians);
    let start_l = if extend { 0.01 * stroke } else { 0.99 * stroke };
    posture[link] = plant.linkage().joint_angle(link, start_l);
    plant.reset(posture).unwrap();
    let mut u = [0.0; 3];
    u[link] = if extend { 1.0 } else { -1.0 };
    let tr = run(&mut plant, u, 20.0);
    let frac = |l: f64| if extend { l / stroke } else { 1.0 - l / stroke };
    let t5 = tr.t[tr
        .l
        .iter()
        .position(|l| frac(l[link]) > 0.05)
        .expect("reaches 5 %")];
    let t95 = tr.t[tr
        .l
        .iter()
        .position(|l| frac(l[link]) > 0.95)
        .expect("reaches 95 %")];
    let cyl = params.actuators.cylinders()[link];
    let area = if extend {
        cyl.head_area()
    } else {
        cyl.rod_area()
    };
    let one_pump = 0.9 * stroke * area / params.hydraulics.pump_max_flow_m3ps;
    (t95 - t5, one_pump)
}

#[test]
fn full_stroke_times_match_pump_flow() {
    // Unloaded cylinder (no gravity, no soil) at |u| = 1: stroke x area / the flow of its
    // circuit, within 15 %. Paper circuit: one pump per link. Production circuit: boom up
    // takes both pumps; arm in both pumps plus regeneration (faster than both pumps into
    // the head area, slower than both pumps into the differential area
    // `A_head - A_rod`); every other motion one pump.
    for variant in VARIANTS {
        for link in [BOOM, ARM, BUCKET] {
            for extend in [true, false] {
                let (t, one_pump) = stroke_time(variant, link, extend, false);
                let what = format!(
                    "{variant:?}: {} {}",
                    LINK_NAMES[link],
                    if extend { "extend" } else { "retract" }
                );
                eprintln!("{what}: 5-95 % stroke in {t:.2} s, one pump's flow {one_pump:.2} s");
                let production = variant == CircuitVariant::Production;
                if production && extend && link == ARM {
                    let c = PlantParams::default().actuators.arm;
                    let differential = one_pump * (c.head_area() - c.rod_area()) / c.head_area();
                    assert!(
                        t < 0.5 * one_pump * 1.15 && t > 0.5 * differential * 0.85,
                        "{what}: {t:.2} s vs both pumps {:.2} s, with full regeneration {:.2} s",
                        0.5 * one_pump,
                        0.5 * differential
                    );
                } else {
                    let expected = if production && extend && link == BOOM {
                        0.5 * one_pump
                    } else {
                        one_pump
                    };
                    assert!(
                        (t / expected - 1.0).abs() <= 0.15,
                        "{what}: {t:.2} s vs {expected:.2} s"
                    );
                }
            }
        }
    }
}

#[test]
fn gravity_loaded_boom_lowers_faster_than_pump_flow_and_raises_at_it() {
    // Under the front's weight the boom raises at pump flow (the load is far below the
    // power limit: one pump in the paper circuit, two in production) but lowers faster
    // than one pump fills the rod sides: gravity drives it and the rod side is filled by
    // the make-up valve (paper circuit) or by regeneration from the head side
    // (production), as on real machines (R300LC-9S: raise 4.0 s, lower 2.5 s).
    for variant in VARIANTS {
        let (up, one_pump_up) = stroke_time(variant, BOOM, true, true);
        let (down, one_pump_down) = stroke_time(variant, BOOM, false, true);
        let pumps = if variant == CircuitVariant::Production {
            2.0
        } else {
            1.0
        };
        let up_expected = one_pump_up / pumps;
        eprintln!("{variant:?}: gravity-loaded boom: raise {up:.2} s (flow {up_expected:.2} s), lower {down:.2} s (one pump {one_pump_down:.2} s)");
        assert!(
            (up / up_expected - 1.0).abs() <= 0.15,
            "{variant:?}: raise {up:.2} s vs {up_expected:.2} s"
        );
        assert!(
            down < one_pump_down,
            "{variant:?}: lower {down:.2} s vs {one_pump_down:.2} s"
        );
    }
}

#[test]
fn end_stop_holds_relief_pressure_without_nan() {
    for variant in VARIANTS {
        let params = params(variant);
        let relief = params.hydraulics.main_relief.cracking_pa;
        for link in [BOOM, ARM, BUCKET] {
            let mut plant = Plant::new(params.clone()).unwrap();
            let mut u = [0.0; 3];
            u[link] = 1.0;
            run(&mut plant, u, 12.0);
            let l = pistons(&plant)[link];
            assert!(
                l > plant.linkage().stroke(link) - 0.005,
                "{variant:?}: {} must be at its end stop",
                LINK_NAMES[link]
            );
            // Hold against the stop for 2 s more and watch the head pressure. Behind
            // a holding valve (the boom's head side in the production circuit) the head
            // is sealed from the pump line once the stop is reached: it keeps the stop's
            // impact pressure less what its port relief passes, so there the pump line
            // is what holds the main relief, and the head stays between the main and
            // the port relief's settings.
            let sealed = variant == CircuitVariant::Production && link == BOOM;
            let port = params.hydraulics.port_relief.cracking_pa;
            let mut worst: f64 = 0.0;
            for _ in 0..200 {
                plant.step(&u).unwrap();
                let st = plant.state();
                let p = st.hyd.p_head[link];
                assert!(p.is_finite());
                let held = if sealed {
                    assert!(
                        p >= relief && p <= port,
                        "{variant:?}: sealed {} head {:.2} MPa outside the main and port reliefs",
                        LINK_NAMES[link],
                        p * 1e-6
                    );
                    st.hyd.p_pump[PUMP_OF_LINK[link]]
                } else {
                    p
                };
                worst = worst.max((held / relief - 1.0).abs());
            }
            let p = plant.state().hyd.p_head[link];
            eprintln!("{variant:?}: {} at end stop: head {:.1} MPa (relief {:.1} MPa, port relief {:.1} MPa{}), worst deviation {:.1} %", LINK_NAMES[link], p * 1e-6, relief * 1e-6, port * 1e-6, if sealed { ", sealed: the pump line's deviation" } else { "" }, worst * 100.0);
            assert!(
                worst <= 0.05,
                "{variant:?}: {}: head pressure off the relief setting by {:.1} %",
                LINK_NAMES[link],
                worst * 100.0
            );
        }
    }
}

#[test]
fn pressing_on_hard_ground_holds_relief_pressure() {
    // Boom down against hard ground: the rod side goes to the relief setting. On the
    // fixed base: the machine's own base lifts its tracks at some 40 kN first
    // (`tests/tipping.rs`).
    for variant in VARIANTS {
        let mut params = params(variant);
        params.switches.base_pitch = false;
        let relief = params.hydraulics.main_relief.cracking_pa;
        let mut soil = SoilParams::hard();
        // Ground 5 cm below the tip at the default posture.
        let tip = Plant::new(params.clone()).unwrap().outputs(&[0.0; 3]).tip;
        soil.point_m = [tip[0], tip[1] - 0.05];
        params.soil = Some(soil);
        let mut plant = Plant::new(params).unwrap();
        run(&mut plant, [-1.0, 0.0, 0.0], 4.0);
        let o = plant.outputs(&[-1.0, 0.0, 0.0]);
        // The boom's rod side at relief presses the tip down with (relief x rod area x
        // moment arm / reach) plus the front's weight: some 60 kN at this posture.
        assert!(
            o.contact_force[1] > 4e4,
            "{variant:?}: the bucket must press on the ground (force {:?})",
            o.contact_force
        );
        let mut worst: f64 = 0.0;
        for _ in 0..100 {
            plant.step(&[-1.0, 0.0, 0.0]).unwrap();
            worst = worst.max((plant.state().hyd.p_rod[BOOM] / relief - 1.0).abs());
        }
        eprintln!("{variant:?}: boom rod side on hard ground: {:.1} MPa, contact force {:.0} N, worst deviation {:.1} %", plant.state().hyd.p_rod[BOOM] * 1e-6, o.contact_force[1], worst * 100.0);
        assert!(worst <= 0.05);
    }
}

/// Piston travel of each link in 1.5 s from the default posture under a constant command.
fn moved(params: &PlantParams, u: [f64; 3]) -> [f64; 3] {
    let mut plant = Plant::new(params.clone()).unwrap();
    let l0 = pistons(&plant);
    let tr = run(&mut plant, u, 1.5);
    let l1 = tr.l.last().unwrap();
    [0, 1, 2].map(|i| l1[i] - l0[i])
}

#[test]
fn boom_and_bucket_share_pump_1() {
    // Both on pump 1, in both circuits: each is slower together than alone (by more than
    // 5 %, far beyond numerical noise). Paper circuit: the arm (pump 2) is not.
    // Production: the arm alone has both pumps (arm 2 confluence) and regeneration; with
    // boom up the boom priority closes the arm 2 confluence and boom 2 shares pump 2, so
    // the arm has at most pump 2's flow and regeneration: below 65 % of its speed alone
    // (half the pump flow, plus what regeneration adds).
    for variant in VARIANTS {
        let p = params(variant);
        let boom = moved(&p, [1.0, 0.0, 0.0])[BOOM];
        let bucket = moved(&p, [0.0, 0.0, 1.0])[BUCKET];
        let arm = moved(&p, [0.0, 1.0, 0.0])[ARM];
        let both = moved(&p, [1.0, 0.0, 1.0]);
        let three = moved(&p, [1.0, 1.0, 1.0]);
        eprintln!(
            "{variant:?}: boom alone {:.0} mm, with bucket {:.0} mm; bucket alone {:.0} mm, with boom {:.0} mm; arm alone {:.0} mm, with boom and bucket {:.0} mm",
            boom * 1e3,
            both[BOOM] * 1e3,
            bucket * 1e3,
            both[BUCKET] * 1e3,
            arm * 1e3,
            three[ARM] * 1e3
        );
        assert!(
            both[BOOM] < 0.95 * boom,
            "{variant:?}: boom with bucket {} vs alone {}",
            both[BOOM],
            boom
        );
        assert!(
            both[BUCKET] < 0.95 * bucket,
            "{variant:?}: bucket with boom {} vs alone {}",
            both[BUCKET],
            bucket
        );
        match variant {
            // The arm has its own pump: its speed barely changes when boom and bucket move.
            CircuitVariant::Paper => assert!(
                (three[ARM] / arm - 1.0).abs() < 0.15,
                "arm alone {arm} vs with boom and bucket {}",
                three[ARM]
            ),
            CircuitVariant::Production => assert!(
                three[ARM] < 0.65 * arm,
                "arm alone {arm} vs with boom and bucket {}",
                three[ARM]
            ),
        }
    }
}

#[test]
fn boom_priority_cuts_the_arm_confluence() {
    // Production circuit, boom up with arm in: with the boom priority (default) the boom
    // moves further and the arm less than with the priority switched off.
    let with = moved(&PlantParams::default(), [1.0, 1.0, 0.0]);
    let mut p = PlantParams::default();
    p.hydraulics.confluence.boom_priority = 0.0;
    let without = moved(&p, [1.0, 1.0, 0.0]);
    eprintln!("boom up + arm in, 1.5 s: with priority boom {:.0} mm arm {:.0} mm; without boom {:.0} mm arm {:.0} mm", with[BOOM] * 1e3, with[ARM] * 1e3, without[BOOM] * 1e3, without[ARM] * 1e3);
    assert!(
        with[BOOM] > 1.05 * without[BOOM],
        "boom {} vs {}",
        with[BOOM],
        without[BOOM]
    );
    assert!(
        with[ARM] < 0.95 * without[ARM],
        "arm {} vs {}",
        with[ARM],
        without[ARM]
    );
}
