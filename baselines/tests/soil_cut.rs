//! Scraping gravel against free space under TDCSA-ISS: what the cutting law (Reece /
//! McKyes, `excavator_env::soil`) and the cut soil collected in the bucket cost in arm
//! effort (issue 10, item 5).
//!
//! `cargo test --release -p excavator-baselines --test soil_cut -- --nocapture` prints the
//! figures of docs/model.md: mean arm effort (time mean of u_arm^2) free vs cut at 10 cm, and free
//! vs scraping on the paper's three surface lines.

use excavator_baselines::eval::run_named;
use excavator_baselines::{make, BaselineConfig, ClosedLoop, Residual};
use excavator_env::task::{Contact, Episode, Scenario};

fn cut(incline_deg: f64, depth_m: f64) -> Scenario {
    let mut s = Scenario::gravel(incline_deg);
    if let Contact::Scraping { depth_m: d, .. } = &mut s.contact {
        *d = depth_m;
    }
    s
}

fn arm_effort(s: &Scenario) -> f64 {
    let r = run_named("tdcsa-iss", &BaselineConfig::default(), s, 0, false).unwrap();
    assert!(r.termination.is_none(), "{}: {:?}", s.name, r.termination);
    r.metrics.effort[1]
}

#[test]
fn a_cut_10_cm_below_the_gravel_surface_costs_more_arm_effort_than_free_space() {
    let free = arm_effort(&Scenario::free_space(0.0));
    let deep = arm_effort(&cut(0.0, 0.1));
    eprintln!(
        "0 deg line, mean arm effort: free space {free:.4}, cut 10 cm deep {deep:.4} ({:+.1} %)",
        100.0 * (deep / free - 1.0)
    );
    assert!(
        deep > free,
        "cutting 10 cm of gravel: {deep} vs free {free}"
    );
}

#[test]
fn while_cutting_the_bucket_feels_the_reece_mckyes_force_and_fills() {
    // The same 10 cm cut under TDCSA-ISS: during the steady part of the stroke the
    // tangential cutting force is the law's `w gamma d^2 N_gamma sin(beta + delta)` at the
    // measured depth and rake angle, and the cut soil ends up in the bucket.
    let s = cut(0.0, 0.1);
    let soil = match &s.contact {
        Contact::Scraping { soil, .. } => *soil,
        Contact::FreeSpace => unreachable!(),
    };
    let table = excavator_env::soil::CuttingTable::new(
        soil.friction_angle_rad,
        soil.friction_coefficient.atan(),
    );
    let (mut n, mut sum_meas, mut sum_law, mut carried) = (0, 0.0, 0.0, 0.0);
    each_step(&s, |ep, u| {
        carried = ep.plant().state().soil.carried_m3;
        if (2.0..6.0).contains(&(ep.steps() as f64 * 0.01)) {
            let o = ep.plant().outputs(&u);
            let (h, _) = table.force(
                o.rake_angle,
                o.penetration,
                soil.cutting_width_m,
                soil.unit_weight_npm3,
                soil.surcharge_pa,
            );
            // Level line: tangent +x. The law's force opposes the tangential motion,
            // through the same regularised sign as the support friction.
            let z = o.tip_rate[0] / soil.friction_smoothing_mps;
            let sgn = z / (1.0 + z * z).sqrt();
            sum_meas += o.cutting_force[0].abs();
            sum_law += h * sgn.abs();
            n += 1;
        }
    });
    let (meas, law) = (sum_meas / n as f64, sum_law / n as f64);
    eprintln!("2-6 s: mean tangential cutting force {meas:.0} N (law at the measured depth and rake {law:.0} N); soil in the bucket at the end {carried:.3} m^3");
    assert!(
        meas > 100.0 && (meas / law - 1.0).abs() < 1e-9,
        "{meas} vs {law}"
    );
    // About width x depth x stroke length (0.95 m x 0.1 m x 4 m = 0.38 m^3).
    assert!((0.25..0.6).contains(&carried), "{carried} m^3");
}

/// Runs one TDCSA-ISS episode of `s` (seed 0, no residual) to its end, calling `each`
/// after every step with the episode and the applied valve command.
fn each_step(s: &Scenario, mut each: impl FnMut(&Episode, [f64; 3])) {
    let iss = make("tdcsa-iss", &BaselineConfig::default(), 0.01).unwrap();
    let (mut lp, _) = ClosedLoop::new(s.clone(), 0, Some(iss), Residual::default()).unwrap();
    loop {
        let st = lp.step(&[0.0; 3]).unwrap();
        assert!(!st.result.terminated, "{}: terminated", s.name);
        each(lp.episode(), st.command);
        if st.result.truncated {
            break;
        }
    }
}

/// Mean tangential cutting force of a TDCSA-ISS episode over its steady part (2-6 s), N.
fn mean_cutting_force(s: &Scenario) -> f64 {
    let (mut n, mut sum) = (0, 0.0);
    each_step(s, |ep, u| {
        if (2.0..6.0).contains(&(ep.steps() as f64 * 0.01)) {
            sum += ep.plant().outputs(&u).cutting_force[0].abs();
            n += 1;
        }
    });
    sum / n as f64
}

#[test]
fn arm_effort_rises_with_the_tangential_cutting_force() {
    // The open-centre circuit is load sensitive: a larger resisting force at the tip raises
    // the arm's load pressure, so more of the pump's flow leaves through the centre bypass
    // and TDCSA-ISS must open the arm spool further for the same speed. The surcharge `q`
    // (the law's `q d N_q` term) is used here only as a knob on the force: it prints how
    // large a tangential resistance a +10 % arm effort takes (docs/model.md's profile).
    let free = arm_effort(&Scenario::free_space(0.0));
    let mut last = free;
    for q in [0.0, 5e3, 1e4, 2e4] {
        let mut s = cut(0.0, 0.1);
        if let Contact::Scraping { soil, .. } = &mut s.contact {
            soil.surcharge_pa = q;
        }
        let (force, effort) = (mean_cutting_force(&s), arm_effort(&s));
        eprintln!(
            "10 cm cut, surcharge {:5.0} Pa: mean tangential cutting force {force:6.0} N, arm effort {effort:.4} ({:+.1} % over free space)",
            q,
            100.0 * (effort / free - 1.0)
        );
        assert!(
            effort > last,
            "surcharge {q}: effort {effort} not above {last}"
        );
        last = effort;
    }
}

#[test]
fn scraping_the_papers_surface_lines_costs_the_arm_little_effort() {
    // docs/model.md ("Soil and effort"): scraping the gravel surface changes the mean arm
    // effort by +0.7 / +0.2 / -0.4 % on the -30 / 0 / +30 deg lines (measured with this
    // test's `--nocapture`, commit ec05d08). Asserted: within +/-2 % of free space on every
    // line (the cohesionless gravel's passive wedge at the surface is small), and on the
    // level line less than the 10 cm cut below the surface costs (+0.7 %): cutting deeper
    // costs more.
    let mut level = None;
    for inc in [-30.0, 0.0, 30.0] {
        let free = arm_effort(&Scenario::free_space(inc));
        let surface = arm_effort(&Scenario::gravel(inc));
        let rel = surface / free - 1.0;
        eprintln!(
            "{inc:+} deg line, mean arm effort: free space {free:.4}, scraping the gravel surface {surface:.4} ({:+.1} %)",
            100.0 * rel
        );
        assert!(
            rel.abs() < 0.02,
            "{inc:+} deg: scraping the surface changes the arm effort by {:+.2} %",
            100.0 * rel
        );
        if inc == 0.0 {
            level = Some(surface);
        }
    }
    let surface = level.unwrap();
    let deep = arm_effort(&cut(0.0, 0.1));
    assert!(
        surface < deep,
        "0 deg: scraping the surface {surface} vs cutting 10 cm deep {deep}"
    );
}

#[test]
fn the_substep_rule_resolves_the_soil_contact() {
    // The plant chooses each substep from the state, the soil contact's modes included
    // (support damping and friction, the cutting force's regularised sign). The valve
    // commands of a TDCSA-ISS run with 96 fixed substeps (4x the old fixed rule; converged)
    // are replayed open loop with the chosen substeps: the tip must follow the same path,
    // on free space, the paper's gravel lines and a 10 cm cut whose cutting force is
    // ~10 kN. (Closed loop the comparison would measure the feedback, not the integrator:
    // a 14-bit resolver step is 2.7 mm at the tip, and any difference that flips one
    // changes the next command.)
    let mut heavy = cut(0.0, 0.1);
    heavy.name = "cut-10cm-10kN".into();
    if let Contact::Scraping { soil, .. } = &mut heavy.contact {
        soil.surcharge_pa = 2e4;
    }
    for s in [
        Scenario::free_space(0.0),
        Scenario::gravel(0.0),
        Scenario::gravel(30.0),
        heavy,
    ] {
        let with = |substeps: u32| {
            let mut s = s.clone();
            s.plant.integrator.substeps = substeps;
            s
        };
        let mut commands = Vec::new();
        each_step(&with(96), |_, u| commands.push(u));
        let replay = |substeps: u32| {
            let (mut ep, _) = Episode::new(with(substeps), 0).unwrap();
            commands
                .iter()
                .map(|u| ep.step(u).unwrap().info.vertical_error_m)
                .collect::<Vec<f64>>()
        };
        let (chosen, fixed) = (replay(0), replay(96));
        let worst = chosen
            .iter()
            .zip(&fixed)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let old = replay(24)
            .iter()
            .zip(&fixed)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        eprintln!(
            "{}: open-loop replay, largest tip vertical difference to 96 fixed substeps: chosen {worst:.2e} m, 24 fixed {old:.2e} m",
            s.name
        );
        // Measured at most 1.27e-5 m (gravel-p30; `--nocapture`, commit ec05d08): the
        // 1e-4 m requirement is within 8x of it, tighter than a 10x band.
        assert!(worst < 1e-4, "{}: {worst} m", s.name);
    }
}
