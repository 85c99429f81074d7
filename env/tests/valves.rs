//! The lowering stroke's valves: the boom and arm holding valves'
//! poppets opening at their pilot pressure, and the EPPR and main-spool hysteresis
//! loops at their stated widths (the class's, on by default);
//! each is absent from the paper's simplified circuit.

use excavator_env::params::{CircuitVariant, PilotParams, ARM, BOOM};
use excavator_env::{Plant, PlantParams};

/// Default parameters with the given circuit.
fn params(variant: CircuitVariant) -> PlantParams {
    let mut p = PlantParams::default();
    p.hydraulics.circuit = variant;
    p
}

/// As [`params`] with the class's EPPR and spool hysteresis (the defaults) set explicitly.
fn with_hysteresis(variant: CircuitVariant) -> PlantParams {
    let mut p = params(variant);
    p.pilot.eppr_hysteresis = PilotParams::CLASS_EPPR_HYSTERESIS;
    p.pilot.spool_hysteresis = PilotParams::CLASS_SPOOL_HYSTERESIS;
    p
}

/// One control step's record of a link: lowering pilot pressure (Pa, on the side that
/// opens its holding valve), poppet opening, head and rod pressures (Pa), piston (m).
#[derive(Debug, Clone, Copy)]
struct Sample {
    t: f64,
    pilot_pa: f64,
    opening: f64,
    p_head: f64,
    p_rod: f64,
    piston: f64,
}

/// A lowering command (boom down, or arm in) on `link` from rest for `seconds`, ramped
/// to full over `ramp_s` (0: a step).
fn lowering_start(p: PlantParams, link: usize, ramp_s: f64, seconds: f64) -> Vec<Sample> {
    let p_max = p.pilot.max_pilot_pressure_pa;
    let mut plant = Plant::new(p).unwrap();
    let sign = if link == BOOM { -1.0 } else { 1.0 };
    let command = |t: f64| {
        let mut u = [0.0; 3];
        u[link] = sign
            * if ramp_s > 0.0 {
                (t / ramp_s).min(1.0)
            } else {
                1.0
            };
        u
    };
    let n = (seconds / plant.control_period()).round() as usize;
    let mut out = Vec::with_capacity(n + 1);
    let mut record = |plant: &Plant, u: [f64; 3]| {
        let s = plant.state();
        out.push(Sample {
            t: s.time_s,
            pilot_pa: sign * s.pilot.pilot[link] * p_max,
            opening: s.pilot.holding[link],
            p_head: s.hyd.p_head[link],
            p_rod: s.hyd.p_rod[link],
            piston: plant.outputs(&u).piston[link],
        })
    };
    record(&plant, [0.0; 3]);
    for k in 0..n {
        let u = command((k + 1) as f64 * plant.control_period());
        plant.step(&u).unwrap();
        record(&plant, u);
    }
    out
}

#[test]
fn lowering_start_opens_the_holding_valve_at_its_cracking_pilot() {
    for link in [BOOM, ARM] {
        let p = params(CircuitVariant::Production);
        let hv = if link == BOOM {
            p.hydraulics.holding.boom
        } else {
            p.hydraulics.holding.arm
        };
        // A lowering command ramped to full over 2 s: the pilot rises ~20 kPa a step.
        let tr = lowering_start(p.clone(), link, 2.0, 1.5);
        let name = ["boom", "arm"][link];
        // The poppet's first opening: the pilot crossed the cracking pressure in the
        // control step before it (the target is zero below it, so the opening is too).
        let k = tr
            .iter()
            .position(|s| s.opening > 0.0)
            .expect("the poppet opens");
        assert!(
            tr[k - 1].pilot_pa <= hv.cracking_pilot_pa
                && tr[k].pilot_pa > hv.cracking_pilot_pa
                && tr[k].pilot_pa - tr[k - 1].pilot_pa < 30e3,
            "{name}: opened between pilots {:.3} and {:.3} MPa, cracking {:.3} MPa",
            tr[k - 1].pilot_pa * 1e-6,
            tr[k].pilot_pa * 1e-6,
            hv.cracking_pilot_pa * 1e-6
        );
        for s in &tr[..k] {
            assert_eq!(s.opening, 0.0, "{name}: open at {:.3} s", s.t);
        }
        // Nothing leaves the sealed chamber before: the piston has not moved.
        let moved_before = (tr[k - 1].piston - tr[0].piston).abs();
        assert!(
            moved_before < 1e-5,
            "{name}: moved {:.3} mm before the poppet opened",
            moved_before * 1e3
        );
        // The poppet follows its first-order lag: within 5 time constants after the
        // pilot reaches the full-open pressure it is over 99 % open.
        let full = tr
            .iter()
            .position(|s| s.pilot_pa >= hv.full_pilot_pa)
            .expect("full pilot");
        let later = tr
            .iter()
            .position(|s| s.t >= tr[full].t + 5.0 * hv.time_constant_s)
            .unwrap();
        assert!(
            tr[later].opening > 0.99,
            "{name}: {:.3} open {:.3} s after full pilot",
            tr[later].opening,
            tr[later].t - tr[full].t
        );
        // And the link then lowers.
        let moved = (tr.last().unwrap().piston - tr[0].piston).abs();
        assert!(moved > 5e-3, "{name}: moved {:.2} mm in 1.5 s", moved * 1e3);
        eprintln!(
            "{name}: poppet opens at {:.3} s, pilot {:.3} MPa (cracking {:.2} MPa), head {:.1} bar, rod {:.1} bar; \
             full pilot {:.2} MPa at {:.3} s, {:.1} % open 5 tau later; {:.1} mm lowered in 1.5 s",
            tr[k].t,
            tr[k].pilot_pa * 1e-6,
            hv.cracking_pilot_pa * 1e-6,
            tr[k].p_head * 1e-5,
            tr[k].p_rod * 1e-5,
            hv.full_pilot_pa * 1e-6,
            tr[full].t,
            100.0 * tr[later].opening,
            moved * 1e3
        );
    }
}

#[test]
fn a_switched_off_or_paper_circuit_holding_valve_stays_out() {
    let mut off = params(CircuitVariant::Production);
    off.hydraulics.holding.boom.enabled = false;
    off.hydraulics.holding.arm.enabled = false;
    for (what, p) in [
        ("switched off", off),
        ("paper circuit", params(CircuitVariant::Paper)),
    ] {
        for link in [BOOM, ARM] {
            let tr = lowering_start(p.clone(), link, 0.0, 0.3);
            assert!(
                tr.iter().all(|s| s.opening == 0.0),
                "{what}: poppet state moved"
            );
            let moved = (tr.last().unwrap().piston - tr[0].piston).abs();
            assert!(moved > 1e-3, "{what}: link {link} did not lower");
        }
    }
}

/// A slow triangular sweep of `link`'s command from 0 to `peak` and back over `2 half_s`
/// seconds; returns (pilot, spool) at the command `at` on the way up and on the way down.
fn sweep(p: PlantParams, link: usize, peak: f64, half_s: f64, at: f64) -> [[f64; 2]; 2] {
    let mut plant = Plant::new(p).unwrap();
    let dt = plant.control_period();
    let n = (half_s / dt).round() as usize;
    let mut up = None;
    let mut down = None;
    for k in 1..=2 * n {
        let frac = if k <= n {
            k as f64 / n as f64
        } else {
            (2 * n - k) as f64 / n as f64
        };
        let mut u = [0.0; 3];
        u[link] = peak * frac;
        plant.step(&u).unwrap();
        let s = plant.state();
        let rec = [s.pilot.pilot[link], s.pilot.spool[link]];
        if k <= n && up.is_none() && u[link] >= at {
            up = Some(rec);
        }
        if k > n && down.is_none() && u[link] <= at {
            down = Some(rec);
        }
    }
    [up.unwrap(), down.unwrap()]
}

#[test]
fn slow_pilot_sweep_shows_the_hysteresis_loops_at_their_widths() {
    // Inside the overlap (the spool never meters: nothing moves), a sweep at r = 0.025/s;
    // the loops' widths at u = 0.15 are the hysteresis widths plus the first-order lags
    // of a ramp on either side: 2 r tau for the EPPR, and on the spool that plus
    // 2 r (2 zeta / w) of the spool's second-order lag.
    let (peak, half_s, at) = (0.25, 10.0, 0.15);
    let r = peak / half_s;
    for variant in [CircuitVariant::Production, CircuitVariant::Paper] {
        let p = with_hysteresis(variant);
        let pil = p.pilot.clone();
        let lag_eppr = 2.0 * r * pil.eppr_time_constant_s;
        let lag_spool =
            lag_eppr + 2.0 * r * 2.0 * pil.spool_damping_ratio / pil.spool_natural_frequency_radps;
        let (h_eppr, h_spool) = if variant == CircuitVariant::Production {
            (pil.eppr_hysteresis, pil.spool_hysteresis)
        } else {
            (0.0, 0.0)
        };
        // Switched off (0): the loops are the lags alone.
        let mut off = params(variant);
        off.pilot.eppr_hysteresis = 0.0;
        off.pilot.spool_hysteresis = 0.0;
        let [up, down] = sweep(off, BOOM, peak, half_s, at);
        assert!(
            (down[0] - up[0] - lag_eppr).abs() < 1e-3,
            "{variant:?}: pilot loop without hysteresis {:.4}",
            down[0] - up[0]
        );
        for link in [BOOM, ARM] {
            let [up, down] = sweep(p.clone(), link, peak, half_s, at);
            let w_pilot = down[0] - up[0];
            let w_spool = down[1] - up[1];
            eprintln!(
                "{variant:?} link {link}: at u = {at}: pilot loop {:.4} (EPPR {:.3} + lag {:.4}), \
                 spool loop {:.4} (EPPR + spool {:.3} + lags {:.4})",
                w_pilot,
                h_eppr,
                lag_eppr,
                w_spool,
                h_eppr + h_spool,
                lag_spool
            );
            assert!(
                (w_pilot - (h_eppr + lag_eppr)).abs() < 1e-3,
                "{variant:?}: pilot loop {w_pilot:.4}"
            );
            assert!(
                (w_spool - (h_eppr + h_spool + lag_spool)).abs() < 1.5e-3,
                "{variant:?}: spool loop {w_spool:.4}"
            );
        }
    }
}

#[test]
fn hysteresis_closes_at_neutral_and_full_command() {
    // Back at zero command the pilot pressure and the spool return to neutral (the
    // valve vents, the springs centre the spool); at full command both reach full.
    let mut plant = Plant::new(with_hysteresis(CircuitVariant::Production)).unwrap();
    for _ in 0..100 {
        plant.step(&[0.25, -0.25, 0.2]).unwrap();
    }
    for _ in 0..300 {
        plant.step(&[0.0; 3]).unwrap();
    }
    let s = plant.state();
    for i in 0..3 {
        assert_eq!(s.pilot.pilot[i], 0.0, "pilot {i}: {:e}", s.pilot.pilot[i]);
        assert!(
            s.pilot.spool[i].abs() < 1e-9,
            "spool {i}: {:e}",
            s.pilot.spool[i]
        );
    }
    for _ in 0..100 {
        plant.step(&[0.0, 0.0, 1.0]).unwrap();
    }
    let s = plant.state();
    assert!(
        (s.pilot.pilot[2] - 1.0).abs() < 1e-6,
        "{}",
        s.pilot.pilot[2]
    );
    assert!(
        (s.pilot.spool[2] - 1.0).abs() < 1e-4,
        "{}",
        s.pilot.spool[2]
    );
}
