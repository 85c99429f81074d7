//! Friction that sticks: a piston at rest holds any net force below
//! breakaway without creeping, slides above it, and a slow reversal dwells at zero speed;
//! decaying states never go subnormal.

use excavator_env::friction::Mode;
use excavator_env::params::{ARM, LINK_NAMES};
use excavator_env::{Plant, PlantParams};

/// A passive front (no hydraulics) whose gravity is scaled so that the most loaded
/// cylinder needs `frac` of its breakaway force to hold the default posture.
fn passive_front(frac: f64) -> (Plant, usize) {
    let mut p = PlantParams::default();
    p.switches.hydraulics = false;
    // The front's friction alone, on the fixed base (a free base pitches a little with
    // the scaled gravity, and the holding forces with it).
    p.switches.base_pitch = false;
    let plant = Plant::new(p.clone()).unwrap();
    let q = plant.state().mech.q;
    let tau = plant.front().gravity_torques(&q);
    let cyl = p.actuators.cylinders();
    // Piston force gravity needs at each cylinder, over its breakaway force (no pressure,
    // so no pin load: breakaway = seal static friction).
    let ratio = [0, 1, 2].map(|i| {
        let (_, jac) = plant.linkage().piston_geom(i, q[i]).unwrap();
        (tau[i] / jac).abs() / cyl[i].static_friction_n
    });
    let worst = (0..3)
        .max_by(|&a, &b| ratio[a].total_cmp(&ratio[b]))
        .unwrap();
    p.mechanics.gravity_mps2 *= frac / ratio[worst];
    (Plant::new(p).unwrap(), worst)
}

#[test]
fn a_piston_at_rest_under_80_percent_of_breakaway_does_not_move() {
    let (mut plant, worst) = passive_front(0.8);
    let l0 = plant.outputs(&[0.0; 3]).piston;
    let o = plant.outputs(&[0.0; 3]);
    eprintln!(
        "{} holds {:.0} N of {:.0} N breakaway",
        LINK_NAMES[worst], o.friction_force[worst], o.breakaway_force[worst]
    );
    assert!((o.friction_force[worst].abs() / o.breakaway_force[worst] - 0.8).abs() < 1e-9);
    for _ in 0..200 {
        plant.step(&[0.0; 3]).unwrap();
    }
    let l1 = plant.outputs(&[0.0; 3]).piston;
    for i in 0..3 {
        let moved = (l1[i] - l0[i]).abs();
        eprintln!("{}: moved {:.3e} mm in 2 s", LINK_NAMES[i], moved * 1e3);
        assert!(
            moved < 1e-4,
            "{} moved {:.4} mm in 2 s",
            LINK_NAMES[i],
            moved * 1e3
        );
    }
    assert_eq!(plant.state().friction, [Mode::Stuck; 3]);
}

#[test]
fn above_breakaway_the_piston_slides() {
    // The same front with gravity at 120 % of the worst cylinder's breakaway.
    let (mut plant, worst) = passive_front(1.2);
    let l0 = plant.outputs(&[0.0; 3]).piston;
    for _ in 0..50 {
        plant.step(&[0.0; 3]).unwrap();
    }
    let moved = (plant.outputs(&[0.0; 3]).piston[worst] - l0[worst]).abs();
    eprintln!(
        "{} at 120 % of breakaway: moved {:.1} mm in 0.5 s",
        LINK_NAMES[worst],
        moved * 1e3
    );
    assert!(moved > 1e-3, "moved only {:.4} mm", moved * 1e3);
}

#[test]
fn a_piston_under_pressure_holds_80_percent_of_breakaway() {
    // The hydraulic front at rest in equilibrium, then the arm's head pressure raised so
    // that the net force on its piston is 80 % of its breakaway force (seal and pin
    // friction at that load); valve at neutral.
    let mut plant = Plant::new(PlantParams::default()).unwrap();
    let area = plant.params().actuators.arm.head_area();
    let base = *plant.state();
    let mut s = base;
    for _ in 0..3 {
        let brk = plant.outputs(&[0.0; 3]).breakaway_force[ARM];
        s.hyd.p_head[ARM] = base.hyd.p_head[ARM] + 0.8 * brk / area;
        plant.set_state(s).unwrap();
    }
    let o = plant.outputs(&[0.0; 3]);
    let ratio = o.friction_force[ARM] / o.breakaway_force[ARM];
    eprintln!(
        "arm holds {:.0} N of {:.0} N breakaway ({ratio:.3})",
        o.friction_force[ARM], o.breakaway_force[ARM]
    );
    assert!((ratio - 0.8).abs() < 0.01, "{ratio}");
    let l0 = o.piston[ARM];
    for _ in 0..200 {
        plant.step(&[0.0; 3]).unwrap();
    }
    let moved = (plant.outputs(&[0.0; 3]).piston[ARM] - l0).abs();
    eprintln!("arm moved {:.3e} mm in 2 s", moved * 1e3);
    assert!(moved < 1e-4, "moved {:.4} mm", moved * 1e3);
}

#[test]
fn a_slow_reversal_dwells_at_zero_speed() {
    // A slow sinusoidal arm command (0.6 at 0.125 Hz): the arm moves in, stops, stays
    // exactly at rest while the forces on it change, then moves out.
    let mut plant = Plant::new(PlantParams::default()).unwrap();
    let w = std::f64::consts::TAU / 8.0;
    let mut trace = Vec::new();
    for k in 0..1200 {
        let t = k as f64 * 0.01;
        let u = [0.0, 0.6 * (w * t).sin(), 0.0];
        plant.step(&u).unwrap();
        let o = plant.outputs(&u);
        trace.push((
            t + 0.01,
            plant.state().mech.qd[ARM],
            plant.state().friction[ARM],
            o.friction_force[ARM],
            o.piston[ARM],
        ));
    }
    // Stuck intervals between a slide in one direction and a slide in the other.
    let mut dwells = Vec::new();
    let mut start: Option<usize> = None;
    let mut last_slide = Mode::Stuck;
    for (k, r) in trace.iter().enumerate() {
        match (r.2, start) {
            (Mode::Stuck, None) => start = Some(k),
            (Mode::Stuck, Some(_)) => {}
            (m, Some(k0)) => {
                if last_slide != Mode::Stuck && m != last_slide {
                    let span = &trace[k0..k];
                    let f_min = span.iter().map(|r| r.3).fold(f64::INFINITY, f64::min);
                    let f_max = span.iter().map(|r| r.3).fold(f64::NEG_INFINITY, f64::max);
                    assert!(
                        span.iter().all(|r| r.1 == 0.0 && r.4 == span[0].4),
                        "moved while stuck"
                    );
                    dwells.push((span.len() as f64 * 0.01, f_max - f_min));
                }
                start = None;
                last_slide = m;
            }
            (m, None) => last_slide = m,
        }
    }
    eprintln!("arm reversals: dwell (s, holding-force swing N): {dwells:?}");
    assert!(dwells.len() >= 2, "{dwells:?}");
    for (d, swing) in &dwells {
        assert!(
            *d >= 0.1 && *swing > 100.0,
            "dwell {d} s, holding force swing {swing} N"
        );
    }
}

#[test]
fn no_state_is_subnormal_after_a_long_hold() {
    // Motion, release, then 120 s at zero command: the decaying pilot and spool states
    // (which once reached 4.9e-324 about 32 s after release) are flushed to zero.
    let mut plant = Plant::new(PlantParams::default()).unwrap();
    for _ in 0..100 {
        plant.step(&[1.0, -1.0, 1.0]).unwrap();
    }
    for _ in 0..12_000 {
        plant.step(&[0.0; 3]).unwrap();
        let x = plant.state().to_vector();
        assert!(
            x.iter().all(|v| *v == 0.0 || v.is_normal()),
            "subnormal state at {} s: {x:?}",
            plant.state().time_s
        );
    }
    let s = plant.state();
    assert!(s
        .pilot
        .pilot
        .iter()
        .chain(&s.pilot.spool)
        .chain(&s.pilot.spool_rate)
        .all(|v| *v == 0.0));
}
