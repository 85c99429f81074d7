//! The scraping task: kinematics, reference geometry and timing, episodes, metrics.

use excavator_env::task::{
    default_attack, inverse_kinematics, welch_psd, Contact, Episode, LineSpec, Reference, Scenario,
    TaskError, OBSERVATION_LAYOUT, OBS_DIM,
};
use excavator_env::{Plant, PlantParams, Randomization};

fn plant() -> Plant {
    Plant::new(PlantParams::default()).unwrap()
}

#[test]
fn forward_and_inverse_kinematics_round_trip() {
    let p = plant();
    let front = p.front();
    let mut checked = 0;
    for ix in 0..=40 {
        for iy in 0..=40 {
            for ia in 0..=12 {
                let tip = [2.0 + 7.0 * ix as f64 / 40.0, -4.0 + 7.0 * iy as f64 / 40.0];
                let phi3 = (-180.0 + 15.0 * ia as f64).to_radians();
                let Some(q) = inverse_kinematics(front.lengths(), tip, phi3) else {
                    continue;
                };
                let fk = front.pins(&q);
                let err = ((fk.tip[0] - tip[0]).powi(2) + (fk.tip[1] - tip[1]).powi(2)).sqrt();
                assert!(
                    err < 1e-9,
                    "tip {tip:?} phi3 {phi3}: FK(IK) off by {err:e} m"
                );
                // And IK(FK) returns the same joint angles (elbow-up branch).
                let q2 = inverse_kinematics(front.lengths(), fk.tip, phi3).unwrap();
                assert!((0..3).all(|i| (q2[i] - q[i]).abs() < 1e-7));
                checked += 1;
            }
        }
    }
    assert!(checked > 5000, "only {checked} reachable samples");
}

#[test]
fn reference_is_straight_at_constant_attack_and_half_a_metre_per_second() {
    let p = plant();
    for incline in [-30.0, 0.0, 30.0] {
        let spec = LineSpec {
            incline_deg: incline,
            ..Default::default()
        };
        let r =
            Reference::new(&spec, p.front(), p.linkage(), 0.01, 1.0, 0f64.to_radians()).unwrap();
        let phi3 = (incline + default_attack(incline)).to_radians();
        let mut max_off: f64 = 0.0;
        let mut max_att: f64 = 0.0;
        let mut peak: f64 = 0.0;
        for pt in &r.points {
            // Straight: the tip from the joint angles (forward kinematics) stays on the line.
            let tip = p.front().pins(&pt.q).tip;
            max_off = max_off.max(r.normal_offset(tip).abs());
            max_att = max_att.max(((pt.q[0] - pt.q[1] - pt.q[2]) - phi3).abs());
            peak = peak.max((pt.tip_rate[0].powi(2) + pt.tip_rate[1].powi(2)).sqrt());
        }
        let n = r.motion_len() - 1;
        let travelled = {
            let (a, b) = (r.points[0].tip, r.points[n].tip);
            ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt()
        };
        let avg = travelled / spec.duration_s;
        eprintln!("{incline:+} deg: off-line {max_off:.1e} m, attack deviation {max_att:.1e} rad, average {avg:.4} m/s, peak {peak:.3} m/s");
        assert!(
            max_off < 1e-6,
            "{incline}: tip leaves the line by {max_off}"
        );
        assert!(
            max_att < 1e-9,
            "{incline}: attack angle varies by {max_att}"
        );
        assert!(
            (avg / 0.5 - 1.0).abs() < 0.01,
            "{incline}: average speed {avg}"
        );
        assert!(
            (0.6..=0.7).contains(&peak),
            "{incline}: peak speed {peak} outside Fig. 10's 0.6-0.7 m/s"
        );
        assert!(
            r.points[0].tip_rate == [0.0, 0.0] && r.points[n].tip_rate[0].abs() < 1e-12,
            "zero speed at both ends"
        );
        // Motion from stretched to folded: the arm folds in by more than 45 deg and the
        // tip comes closer to the boom foot.
        assert!(r.points[n].q[1] > r.points[0].q[1] + 45f64.to_radians());
        let reach = |p: [f64; 2]| p[0].hypot(p[1]);
        assert!(reach(r.points[n].tip) < reach(r.points[0].tip) - 1.0);
    }
}

#[test]
fn piston_derivatives_are_consistent_with_finite_differences() {
    let p = plant();
    for incline in [-30.0, 0.0, 30.0] {
        let spec = LineSpec {
            incline_deg: incline,
            ..Default::default()
        };
        let r = Reference::new(&spec, p.front(), p.linkage(), 0.01, 0.0, 0.0).unwrap();
        let dt = r.dt;
        let mut worst_v: f64 = 0.0;
        let mut worst_a: f64 = 0.0;
        for k in 1..r.points.len() - 1 {
            let (a, b, c) = (&r.points[k - 1], &r.points[k], &r.points[k + 1]);
            for i in 0..3 {
                let fd_v = (c.l[i] - a.l[i]) / (2.0 * dt);
                let fd_a = (c.l[i] - 2.0 * b.l[i] + a.l[i]) / (dt * dt);
                worst_v = worst_v.max((fd_v - b.ld[i]).abs());
                worst_a = worst_a.max((fd_a - b.ldd[i]).abs());
            }
        }
        // Central differences at 10 ms carry O(dt^2) error: ~1e-5 m/s and a few mm/s^2
        // where the ramps change the acceleration.
        assert!(worst_v < 1e-4, "{incline}: l_d' off by {worst_v} m/s");
        assert!(worst_a < 2e-2, "{incline}: l_d'' off by {worst_a} m/s^2");
    }
}

#[test]
fn infeasible_lines_name_the_first_failing_point() {
    let p = plant();
    let far = LineSpec {
        start_m: Some([12.0, -1.95]),
        ..Default::default()
    };
    match Reference::new(&far, p.front(), p.linkage(), 0.01, 1.0, 0.0) {
        Err(e @ excavator_env::task::ReferenceError::Infeasible { index: 0, .. }) => {
            assert!(e.to_string().contains("point 0"))
        }
        other => panic!("expected infeasible at point 0, got {other:?}"),
    }
    // A line that starts inside the workspace and runs into the machine fails later on.
    let long = LineSpec {
        length_m: 9.0,
        ..Default::default()
    };
    match Reference::new(&long, p.front(), p.linkage(), 0.01, 1.0, 0.0) {
        Err(excavator_env::task::ReferenceError::Infeasible { index, t, .. }) => {
            assert!(index > 10 && t > 0.1, "index {index}")
        }
        other => panic!("expected a later infeasible point, got {other:?}"),
    }
    let steep = LineSpec {
        incline_deg: 50.0,
        ..Default::default()
    };
    assert!(Reference::new(&steep, p.front(), p.linkage(), 0.01, 1.0, 0.0).is_err());
    // Through an episode the error is typed too.
    let s = Scenario {
        line: far,
        ..Scenario::default()
    };
    assert!(matches!(Episode::new(s, 0), Err(TaskError::Reference(_))));
}

#[test]
fn default_lines_are_feasible_at_every_incline_within_the_circuit_flow() {
    // Any incline in [-45, 45] deg gets a feasible default line whose peak hydraulic
    // demand stays below the default (production) circuit's capacity.
    let p = plant();
    let params = PlantParams::default();
    let mut worst: f64 = 0.0;
    for k in 0..=90 {
        let incline = -45.0 + k as f64;
        let spec = LineSpec {
            incline_deg: incline,
            ..Default::default()
        };
        let r = Reference::new(&spec, p.front(), p.linkage(), 0.01, 1.0, 1f64.to_radians())
            .unwrap_or_else(|e| panic!("{incline} deg: {e}"));
        let d = r.flow_demand(&params);
        if [-30.0, 0.0, 30.0].contains(&incline) {
            eprintln!(
                "{incline:+} deg: cylinder demand {:.2} {:.2} {:.2}, pump demand {:.2} {:.2}",
                d.cylinder[0], d.cylinder[1], d.cylinder[2], d.pump[0], d.pump[1]
            );
        }
        worst = worst.max(d.worst());
    }
    eprintln!("worst peak demand over -45..45 deg: {worst:.3}");
    assert!(worst < 0.95, "peak demand {worst}");
    // The paper's placement, as the class's flow allows it: every default line runs
    // through track level (the ground, 1.95 m below the boom foot) at its midpoint. The
    // paper's circuit (no confluence) could not deliver the level one with the 10 %
    // margin the placement keeps: its arm pump would need 98 % of its flow at the peak.
    for (incline, mid, _) in excavator_env::task::reference::PLACEMENTS {
        assert!(
            (mid[1] + 1.95).abs() < 1e-9,
            "{incline} deg line midpoint at {mid:?}"
        );
    }
    let level = Reference::new(
        &LineSpec::default(),
        p.front(),
        p.linkage(),
        0.01,
        1.0,
        1f64.to_radians(),
    )
    .unwrap();
    let mut paper = PlantParams::default();
    paper.hydraulics.circuit = excavator_env::params::CircuitVariant::Paper;
    let (d, d_paper) = (level.flow_demand(&params), level.flow_demand(&paper));
    eprintln!(
        "level line at track level: peak demand {:.2} (production), arm pump {:.2} (paper circuit)",
        d.worst(),
        d_paper.pump[1]
    );
    assert!(d.worst() <= 0.9 && d_paper.pump[1] > 0.9);
}

#[test]
fn presets_of_the_paper_grid_are_feasible() {
    use excavator_env::task::scenario::{CUT_PRESETS, PRESETS};
    for &name in PRESETS.iter().chain(&CUT_PRESETS) {
        let s = Scenario::preset(name).unwrap();
        assert_eq!(s.name, name);
        Episode::new(s, 0).unwrap_or_else(|e| panic!("{name}: {e}"));
    }
    assert!(Scenario::preset("free-45").is_err());
    assert!(Scenario::preset("cut-gravel-7").is_err() && Scenario::preset("cut-peat-5").is_err());
}

fn roll(
    s: &Scenario,
    seed: u64,
    steps: usize,
) -> (
    Vec<[f64; OBS_DIM]>,
    Vec<f64>,
    excavator_env::task::EpisodeMetrics,
) {
    let (mut ep, obs0) = Episode::new(s.clone(), seed).unwrap();
    let mut obs = vec![obs0];
    let mut rewards = vec![];
    for k in 0..steps {
        let t = k as f64 * 0.01;
        let u = [
            0.6 * (1.3 * t).sin(),
            0.5 * (0.7 * t).cos(),
            0.4 * (2.0 * t).sin(),
        ];
        let r = ep.step(&u).unwrap();
        obs.push(r.obs);
        rewards.push(r.reward);
        if r.terminated || r.truncated {
            break;
        }
    }
    (obs, rewards, ep.metrics())
}

#[test]
fn same_seed_same_episode_other_seed_differs_with_randomisation() {
    let mut s = Scenario::gravel(0.0);
    s.randomization = Randomization {
        front_mass_rel: 0.2,
        payload_kg: [0.0, 500.0],
        bulk_modulus_rel: 0.3,
        valve_gain_rel: 0.1,
        friction_rel: 0.2,
    };
    s.angle_noise_rad = 2e-4;
    s.limits.max_tracking_error_m = 100.0;
    let a = roll(&s, 11, 300);
    let b = roll(&s, 11, 300);
    let c = roll(&s, 12, 300);
    assert_eq!(a.0, b.0);
    assert_eq!(a.1, b.1);
    assert_eq!(a.2, b.2);
    assert_ne!(a.1, c.1);
    assert_ne!(a.2, c.2);
}

/// The observation recomputed from the episode's public state, element by element as
/// [`OBSERVATION_LAYOUT`] documents it, before clipping: `prev_q` the measured angles
/// of the step before, `err_int` the integral of `l_d - l` (m s), `prev_u` the last
/// command.
fn documented_observation(
    ep: &Episode,
    prev_q: &[f64; 3],
    err_int: &[f64; 3],
    prev_u: &[f64; 3],
) -> [f64; OBS_DIM] {
    let m = ep.measurement();
    let dt = ep.plant().control_period();
    let (rf, k) = (ep.reference(), ep.steps());
    let r = rf.at(k);
    let mut o = [0.0; OBS_DIM];
    for i in 0..3 {
        o[i] = m.q[i];
        o[3 + i] = (m.q[i] - prev_q[i]) / dt;
        o[6 + i] = (r.l[i] - m.piston[i]) * 100.0;
        o[9 + i] = err_int[i] * 100.0;
        // Previews 10, 50 and 100 ms ahead.
        for (j, ahead) in [1, 5, 10].into_iter().enumerate() {
            o[12 + 3 * j + i] = (rf.at(k + ahead).l[i] - m.piston[i]) * 100.0;
        }
        o[21 + i] = r.ld[i];
        o[26 + i] = m.p_head[i] / 1e7;
        o[29 + i] = m.p_rod[i] / 1e7;
        o[32 + i] = prev_u[i];
    }
    o[24] = m.p_pump[0] / 1e7;
    o[25] = m.p_pump[1] / 1e7;
    o[35] = ep.plant().state().time_s / ep.scenario().line.duration_s;
    o[36] = rf.normal_offset(ep.plant().front().pins(&m.q).tip) * 100.0;
    // The base's pitch and its rate, mrad.
    let b = ep.plant().state().base;
    o[37] = b.pitch_rad * 1e3;
    o[38] = b.pitch_rate_radps * 1e3;
    o
}

/// Steps `ep` with `command(k)` to its end, checking after every step that each element
/// of the observation is its documented quantity clipped to its bounds; returns how many
/// times each element was clipped.
fn check_observations(ep: &mut Episode, command: impl Fn(usize) -> [f64; 3]) -> [usize; OBS_DIM] {
    let mut clipped = [0; OBS_DIM];
    let mut err_int = [0.0; 3];
    let dt = ep.plant().control_period();
    for k in 0.. {
        let prev_q = ep.measurement().q;
        let u = command(k);
        let r = ep.step(&u).unwrap();
        let l_d = ep.current_reference().l;
        for i in 0..3 {
            err_int[i] += (l_d[i] - ep.measurement().piston[i]) * dt;
        }
        let want = documented_observation(ep, &prev_q, &err_int, &u);
        for (j, (name, _, lo, hi)) in OBSERVATION_LAYOUT.iter().enumerate() {
            let v = r.obs[j];
            if want[j] < *lo || want[j] > *hi {
                clipped[j] += 1;
                // Outside its bounds the element is the bound itself.
                let bound = if want[j] < *lo { *lo } else { *hi };
                assert_eq!(v, bound, "step {k}: {name} = {v}, unclipped {}", want[j]);
            } else {
                assert!(
                    (v - want[j]).abs() <= 1e-9 * want[j].abs().max(1.0),
                    "step {k}: {name} = {v}, documented {}",
                    want[j]
                );
            }
        }
        if r.terminated || r.truncated {
            break;
        }
    }
    clipped
}

#[test]
fn observations_are_their_documented_quantities_within_their_bounds() {
    // A 30 deg free-space episode under smooth commands: every element is the quantity
    // its layout names, and none of them needs clipping (the bounds hold these values).
    let mut s = Scenario::free_space(30.0);
    s.limits.max_tracking_error_m = 100.0;
    let (mut ep, _) = Episode::new(s, 3).unwrap();
    let clipped = check_observations(&mut ep, |k| {
        let t = k as f64 * 0.01;
        [
            0.6 * (1.3 * t).sin(),
            0.5 * (0.7 * t).cos(),
            0.4 * (2.0 * t).sin(),
        ]
    });
    let names: Vec<_> = (0..OBS_DIM)
        .filter(|&j| clipped[j] > 0)
        .map(|j| (OBSERVATION_LAYOUT[j].0, clipped[j]))
        .collect();
    // Progress (time over the motion's duration) is clipped to 1 during the settle time;
    // the vertical error only past the default 1 m tracking limit, which this scenario
    // raised so that the open-loop episode runs to its end.
    assert_eq!(names[0].0, "progress", "clipped: {names:?}");
    assert!(
        names[1..].iter().all(|(n, _)| *n == "vertical_error"),
        "clipped: {names:?}"
    );
}

#[test]
fn out_of_range_quantities_are_clipped_to_their_bounds() {
    // Holding every valve against the reference for a long settle time drives the tip
    // far from the line: the vertical error leaves its +/-100 cm and the observation
    // holds it at the bound (checked element by element).
    let mut s = Scenario::free_space(0.0);
    s.limits.max_tracking_error_m = 100.0;
    s.limits.max_dig_depth_m = 100.0;
    s.settle_s = 20.0;
    let (mut ep, _) = Episode::new(s, 0).unwrap();
    let clipped = check_observations(&mut ep, |_| [1.0, -1.0, 1.0]);
    assert!(clipped[36] > 0, "vertical error not clipped: {clipped:?}");
    assert!(clipped[35] > 0, "progress not clipped: {clipped:?}");
}

#[test]
fn bad_actions_are_rejected_and_change_nothing() {
    let (mut ep, _) = Episode::new(Scenario::default(), 0).unwrap();
    ep.step(&[0.1, 0.1, 0.1]).unwrap();
    let state = *ep.plant().state();
    let steps = ep.steps();
    assert!(matches!(
        ep.step(&[0.0, 0.0]),
        Err(TaskError::ActionLength {
            expected: 3,
            got: 2
        })
    ));
    assert!(matches!(
        ep.step(&[0.0, 0.0, 0.0, 0.0]),
        Err(TaskError::ActionLength { .. })
    ));
    assert!(matches!(
        ep.step(&[0.0, f64::NAN, 0.0]),
        Err(TaskError::Action(_))
    ));
    assert!(matches!(
        ep.step(&[2.0, 0.0, 0.0]),
        Err(TaskError::Action(_))
    ));
    assert_eq!(*ep.plant().state(), state);
    assert_eq!(ep.steps(), steps);
    // A failed reset keeps the episode too.
    let bad = Scenario {
        line: LineSpec {
            incline_deg: 80.0,
            ..Default::default()
        },
        ..Scenario::default()
    };
    assert!(ep.reset(1, Some(bad)).is_err());
    assert_eq!(*ep.plant().state(), state);
}

#[test]
fn episode_terminates_when_the_tip_is_left_behind_and_truncates_at_the_end() {
    // u = 0: the tip stays put while the reference moves on: terminated once it is 1 m
    // behind (0.5 m/s average: a little after 2 s).
    let (mut ep, _) = Episode::new(Scenario::default(), 0).unwrap();
    let mut k = 0;
    let end = loop {
        let r = ep.step(&[0.0; 3]).unwrap();
        k += 1;
        if r.terminated || r.truncated {
            break r;
        }
    };
    assert!(end.terminated && !end.truncated);
    assert!(end.info.termination.unwrap().contains("from its reference"));
    assert!((150..400).contains(&k), "terminated after {k} steps");
    assert!(matches!(ep.step(&[0.0; 3]), Err(TaskError::EpisodeOver)));
    // With the limit lifted it runs to the end of the motion plus the settle time.
    let mut s = Scenario::default();
    s.limits.max_tracking_error_m = 100.0;
    let (mut ep, _) = Episode::new(s, 0).unwrap();
    let mut k = 0;
    loop {
        let r = ep.step(&[0.0; 3]).unwrap();
        k += 1;
        if r.terminated || r.truncated {
            assert!(r.truncated);
            break;
        }
    }
    assert_eq!(k, 900, "8 s motion + 1 s settle at 100 Hz");
    assert_eq!(ep.metrics().steps, 900);
}

#[test]
fn scraping_ground_holds_the_bucket_up() {
    // Pushing the boom down on the gravel surface: the tip stays within a few cm of it,
    // while in free space the same command drops it far below.
    let push = |contact: Contact| {
        let mut s = Scenario {
            contact,
            ..Scenario::default()
        };
        s.limits.max_tracking_error_m = 100.0;
        s.limits.max_dig_depth_m = 100.0;
        let (mut ep, _) = Episode::new(s, 0).unwrap();
        let mut r = None;
        for _ in 0..100 {
            r = Some(ep.step(&[-0.6, 0.0, 0.0]).unwrap());
        }
        r.unwrap().info.vertical_error_m
    };
    let free = push(Contact::FreeSpace {});
    let gravel = push(Scenario::gravel(0.0).contact);
    eprintln!("boom down 1 s: free space {free:.3} m, on gravel {gravel:.3} m");
    assert!(free < -0.3);
    assert!(gravel > -0.1 && gravel < 0.0);
}

#[test]
fn psd_of_a_sine_peaks_at_its_frequency_and_dc_follows_the_normalisation() {
    let fs = 100.0;
    let f0 = 3.125; // on a bin of a 256-point segment
    let x: Vec<f64> = (0..2000)
        .map(|k| 2.0 * (2.0 * std::f64::consts::PI * f0 * k as f64 / fs).sin())
        .collect();
    let (f, p) = welch_psd(&x, fs, 256);
    let k = (0..p.len()).max_by(|&a, &b| p[a].total_cmp(&p[b])).unwrap();
    assert!((f[k] - f0).abs() < 1e-9, "peak at {} Hz", f[k]);
    // Parseval: the one-sided PSD integrates to the variance (A^2 / 2 = 2).
    let var: f64 = p.iter().sum::<f64>() * fs / 256.0;
    assert!((var - 2.0).abs() < 0.02, "integrated PSD {var}");
    // A constant c: P(0) = c^2 N / (1.5 fs) for the Hann window.
    let c = 0.03;
    let (_, p) = welch_psd(&vec![c; 1000], fs, 256);
    let expected = c * c * 256.0 / (1.5 * fs);
    assert!(
        (p[0] / expected - 1.0).abs() < 1e-9,
        "DC {} vs {expected}",
        p[0]
    );
    assert!(p[5] < 1e-20, "a constant has no power away from DC");
}

/// The reward is the documented function of the true state: `1 - w_v g(e_v / s_v) - w_q
/// mean_i g(e_qi / s_q) - w_u g(|u - u_prev| / s_u)`, `g(x) = x^2 / (1 + x^2)`, with `e_v`
/// the true tip's distance above the line (from the plant's pins and the line's geometry,
/// not from the task's own figure) and `e_q` the reference minus the plant's joint angles;
/// bounded in [0, 1] even for open-loop commands that drive the tip far off the line;
/// weights summing above 1 are refused.
#[test]
fn reward_is_in_0_1_and_is_the_documented_function_of_the_true_errors() {
    let mut s = Scenario::free_space(0.0);
    s.limits.max_tracking_error_m = 100.0;
    s.limits.max_dig_depth_m = 100.0;
    let (mut ep, _) = Episode::new(s.clone(), 0).unwrap();
    let w = s.reward.clone();
    let g = |x: f64| x * x / (1.0 + x * x);
    let mut worst = 1.0f64;
    let mut prev = [0.0f64; 3];
    for k in 0..900 {
        let t = k as f64 * 0.01;
        let u = [(3.0 * t).sin(), -(2.0 * t).cos(), 0.8];
        let r = ep.step(&u).unwrap();
        assert!((0.0..=1.0).contains(&r.reward), "step {k}: {}", r.reward);
        // The true errors, from the plant and the line.
        let tip = ep.plant().world_pins().tip;
        let line = ep.reference();
        let e_v =
            (tip[0] - line.start[0]) * line.normal[0] + (tip[1] - line.start[1]) * line.normal[1];
        let (q, q_ref) = (ep.plant().state().mech.q, ep.current_reference().q);
        let js = w.joint_scale_deg.to_radians();
        let du = (0..3).map(|i| (u[i] - prev[i]).powi(2)).sum::<f64>().sqrt();
        let expected = 1.0
            - w.vertical_weight * g(e_v / w.vertical_scale_m)
            - w.joint_weight * (0..3).map(|i| g((q_ref[i] - q[i]) / js)).sum::<f64>() / 3.0
            - w.command_rate_weight * g(du / w.command_rate_scale);
        assert!(
            (r.reward - expected).abs() < 1e-9,
            "step {k}: reward {} vs {expected} from the true errors",
            r.reward
        );
        prev = u;
        assert!(r
            .info
            .reward_terms
            .iter()
            .zip([
                s.reward.vertical_weight,
                s.reward.joint_weight,
                s.reward.command_rate_weight
            ])
            .all(|(c, w)| *c >= 0.0 && *c <= w));
        worst = worst.min(r.reward);
        if r.terminated || r.truncated {
            break;
        }
    }
    // Far off the line the vertical term saturates towards its weight.
    assert!(worst < 0.3, "worst reward {worst}");
    s.reward.joint_weight = 0.5;
    assert!(Episode::new(s, 0).is_err());
}
