//! The closed loop of `closed_loop.rs`: zero action is the controller alone, bit for bit;
//! the residual's authority is bounded so that random actions over whole episodes stay
//! within the bound (no termination, RMS vertical error under 3 cm) on every
//! scenario of the paper's grid.

use excavator_baselines::{make, BaselineConfig, ClosedLoop, ControlInput, Residual};
use excavator_env::task::{Episode, Scenario};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn iss() -> Box<dyn excavator_baselines::Controller> {
    make("tdcsa-iss", &BaselineConfig::default(), 0.01).unwrap()
}

/// The paper's grid: the presets ([`excavator_env::task::scenario::PRESETS`]).
fn grid() -> Vec<Scenario> {
    excavator_env::task::scenario::PRESETS
        .iter()
        .map(|n| Scenario::preset(n).unwrap())
        .collect()
}

/// The loop written out by hand (controller, then episode), as `excavator eval` ran it
/// before the loop had one home: the zero residual must reproduce it bit for bit. A zero
/// action takes the same path as any other (no shortcut in `ClosedLoop::step`): the
/// reference residual shifts the piston references by zero through the first-order
/// kinematics, the command residual adds zero and tells the controller the applied
/// command; on every scenario of the grid each must leave every bit as it was.
#[test]
fn zero_action_is_the_controller_alone_bit_for_bit() {
    for residual in [Residual::default(), Residual::Command { scale: 0.2 }] {
        for sc in grid() {
            let (mut lp, _) = ClosedLoop::new(sc.clone(), 0, Some(iss()), residual).unwrap();
            let (mut ep, _) = Episode::new(sc.clone(), 0).unwrap();
            let mut c = iss();
            c.reset();
            loop {
                let r = *ep.current_reference();
                let input = ControlInput {
                    t: ep.steps() as f64 * 0.01,
                    l: ep.measurement().piston,
                    l_d: r.l,
                    ld_d: r.ld,
                    ldd_d: r.ldd,
                };
                let u = c.update(&input).u;
                let a = ep.step(&u).unwrap();
                let b = lp.step(&[0.0; 3]).unwrap();
                assert_eq!(u.map(f64::to_bits), b.command.map(f64::to_bits));
                assert_eq!(a.obs.map(f64::to_bits), b.result.obs.map(f64::to_bits));
                assert_eq!(a.reward.to_bits(), b.result.reward.to_bits());
                if a.terminated || a.truncated {
                    assert_eq!(
                        (a.terminated, a.truncated),
                        (b.result.terminated, b.result.truncated)
                    );
                    break;
                }
            }
        }
    }
}

/// The residual mode's acceptance: uniform random residual actions in [-1, 1] at every step of a
/// whole episode, on each scenario of the paper's grid: no termination and an RMS
/// vertical error under 3 cm.
#[test]
fn uniform_random_actions_keep_every_grid_scenario_within_3_cm_rms() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    for sc in grid() {
        let (mut lp, _) = ClosedLoop::new(sc.clone(), 0, Some(iss()), Residual::default()).unwrap();
        let (mut sum2, mut n, mut worst) = (0.0, 0usize, 0.0f64);
        loop {
            let a: [f64; 3] = std::array::from_fn(|_| rng.random_range(-1.0..=1.0));
            let s = lp.step(&a).unwrap();
            let e = s.result.info.vertical_error_m;
            sum2 += e * e;
            n += 1;
            worst = worst.max(e.abs());
            assert!(
                !s.result.terminated,
                "{}: terminated at step {n}: {:?}",
                sc.name, s.result.info.termination
            );
            if s.result.truncated {
                break;
            }
        }
        let rms_cm = (sum2 / n as f64).sqrt() * 100.0;
        println!(
            "{}: random actions, RMS {rms_cm:.3} cm, max {:.3} cm over {n} steps",
            sc.name,
            worst * 100.0
        );
        assert_eq!(n, 900);
        assert!(rms_cm < 3.0, "{}: RMS {rms_cm} cm", sc.name);
    }
}

/// A constant action of +1 on the normal offset moves the tip by about its authority: the
/// mean vertical error over the motion's steady middle rises by its 2 cm (within a third: the
/// loop tracks the shifted reference with its own error).
#[test]
fn a_constant_normal_offset_moves_the_tip_by_its_authority() {
    let sc = Scenario::preset("free-0").unwrap();
    let mean_mid = |a: [f64; 3]| {
        let (mut lp, _) = ClosedLoop::new(sc.clone(), 0, Some(iss()), Residual::default()).unwrap();
        let mut v = Vec::new();
        for k in 0..900 {
            let s = lp.step(&a).unwrap();
            if (300..600).contains(&k) {
                v.push(s.result.info.vertical_error_m);
            }
        }
        v.iter().sum::<f64>() / v.len() as f64
    };
    let shift = mean_mid([1.0, 0.0, 0.0]) - mean_mid([0.0; 3]);
    println!(
        "mean vertical shift for a +1 normal action: {:.2} cm",
        shift * 100.0
    );
    let Residual::Reference { tip_normal_m, .. } = Residual::default() else {
        unreachable!("the default residual shifts the reference")
    };
    assert!(
        (shift - tip_normal_m).abs() < tip_normal_m / 3.0,
        "shift {shift} m for an authority of {tip_normal_m} m"
    );
}

/// Bad actions are refused and change nothing.
#[test]
fn bad_actions_are_refused_and_change_nothing() {
    let sc = Scenario::preset("free-0").unwrap();
    let (mut a, _) = ClosedLoop::new(sc.clone(), 0, Some(iss()), Residual::default()).unwrap();
    let (mut b, _) = ClosedLoop::new(sc, 0, Some(iss()), Residual::default()).unwrap();
    assert!(a.step(&[0.0, 0.0]).is_err());
    assert!(a.step(&[f64::NAN, 0.0, 0.0]).is_err());
    assert!(a.step(&[1.5, 0.0, 0.0]).is_err());
    let x = a.step(&[0.5, -0.5, 0.25]).unwrap();
    let y = b.step(&[0.5, -0.5, 0.25]).unwrap();
    assert_eq!(
        x.result.obs.map(f64::to_bits),
        y.result.obs.map(f64::to_bits)
    );
}

/// The observation's bounds hold the paper's runs: under TDCSA-ISS (zero residual) on
/// every scenario of the grid no element reaches a bound (a clipped element sits exactly
/// on one), except progress, held at 1 through the settle time; and the units keep every
/// element within +/-10, as `OBSERVATION_LAYOUT` says they are chosen to (largest
/// measured: 3.63, the arm's rod pressure in 10 MPa; `cargo test --release -p
/// excavator-baselines --test all closed_loop::observations -- --nocapture` prints them all).
#[test]
fn observations_of_the_papers_runs_stay_inside_their_bounds() {
    use excavator_env::task::OBSERVATION_LAYOUT;
    let mut largest = [0.0f64; excavator_env::task::OBS_DIM];
    for sc in grid() {
        let (mut lp, obs0) =
            ClosedLoop::new(sc.clone(), 0, Some(iss()), Residual::default()).unwrap();
        let mut all = vec![obs0];
        loop {
            let s = lp.step(&[0.0; 3]).unwrap();
            all.push(s.result.obs);
            if s.result.terminated || s.result.truncated {
                break;
            }
        }
        for o in &all {
            for (j, (name, _, lo, hi)) in OBSERVATION_LAYOUT.iter().enumerate() {
                let v = o[j];
                largest[j] = largest[j].max(v.abs());
                if *name != "progress" {
                    assert!(*lo < v && v < *hi, "{}: {name} = {v} at a bound", sc.name);
                }
            }
        }
    }
    for (j, (name, ..)) in OBSERVATION_LAYOUT.iter().enumerate() {
        println!("{name}: largest |value| {:.3}", largest[j]);
    }
    let worst = largest.iter().cloned().fold(0.0, f64::max);
    assert!(worst < 10.0, "largest |observation| {worst}");
}
