//! The integrator: the chosen substep is inside RK4's stability region for the
//! linearised plant at demanding operating points, and the solution has converged.

use excavator_env::plant::N_STATES;
use excavator_env::{Plant, PlantParams, PlantState};
use nalgebra::{Complex, SMatrix, Schur};

/// RK4 amplification factor for z = lambda dt.
fn rk4_gain(z: Complex<f64>) -> f64 {
    let one = Complex::new(1.0, 0.0);
    (one + z + z * z / 2.0 + z * z * z / 6.0 + z * z * z * z / 24.0).norm()
}

/// Operating points: at rest, moving at full speed, pressed against end stops, lifting off.
fn operating_points() -> Vec<(PlantState, [f64; 3])> {
    let mut pts = Vec::new();
    for (u, secs) in [
        ([0.0, 0.0, 0.0], 1.0),
        ([1.0, 1.0, 1.0], 1.5),
        ([-1.0, -1.0, -1.0], 1.0),
        ([-1.0, -1.0, -1.0], 10.0),
        ([1.0, -1.0, 1.0], 12.0),
        ([0.5, 0.45, -0.5], 2.0),
    ] {
        let mut plant = Plant::new(PlantParams::default()).unwrap();
        for _ in 0..(secs / plant.control_period()) as usize {
            plant.step(&u).unwrap();
        }
        pts.push((*plant.state(), u));
    }
    // Lift-off: boom and arm from their retracted ends (smallest head volumes) at full
    // extend command, at the instants the pump pressures reach the head pressures (both
    // meter-in paths of the production circuit's confluence in their laminar band).
    for secs in [0.08, 0.10, 0.12, 0.14] {
        let u = [1.0, 1.0, 0.0];
        let mut plant = Plant::new(PlantParams::default()).unwrap();
        let mut q = Plant::DEFAULT_POSTURE_DEG.map(f64::to_radians);
        q[0] = plant.linkage().joint_angle(0, 0.0);
        q[1] = plant.linkage().joint_angle(1, 0.0);
        plant.reset(q).unwrap();
        for _ in 0..(secs / plant.control_period()).round() as usize {
            plant.step(&u).unwrap();
        }
        pts.push((*plant.state(), u));
    }
    // Along the benchmark's command mix (sines of different periods on all three valves,
    // `excavator bench plant`): partial and full openings at mid-stroke, where the
    // substep chosen from the state is longest.
    let mut plant = Plant::new(PlantParams::default()).unwrap();
    let w = std::f64::consts::TAU;
    for k in 0..1000 {
        let t = k as f64 * plant.control_period();
        let u = [
            0.9 * (w * t / 6.0).sin(),
            0.8 * (w * t / 5.0).sin(),
            0.7 * (w * t / 3.0).sin(),
        ];
        if k % 25 == 0 {
            pts.push((*plant.state(), u));
        }
        plant.step(&u).unwrap();
    }
    pts
}

/// The largest RK4 amplification over the decaying modes of the plant linearised at `s`
/// (friction modes held) for the substep the plant chooses there, and that `|lambda dt|`.
fn gain_at(plant: &Plant, s: &PlantState, u: &[f64; 3], stretch: f64) -> (f64, f64) {
    let dt = stretch * plant.control_period() / plant.equal_substeps_at(s, u) as f64;
    let x0 = s.to_vector();
    let f0 = plant.state_derivative(s, u);
    let mut jac = SMatrix::<f64, N_STATES, N_STATES>::zeros();
    for j in 0..N_STATES {
        let h = 1e-7 * x0[j].abs().max(1e-3);
        let mut x = x0;
        x[j] += h;
        let f = plant.state_derivative(&s.with_vector(&x), u);
        for i in 0..N_STATES {
            jac[(i, j)] = (f[i] - f0[i]) / h;
        }
    }
    let scale: [f64; N_STATES] =
        std::array::from_fn(|i| if (6..14).contains(&i) { 1e7 } else { 1.0 });
    for i in 0..N_STATES {
        for j in 0..N_STATES {
            jac[(i, j)] *= scale[j] / scale[i];
        }
    }
    // Up to 1e7 QR iterations: at a few states (joints at their end stops) the free base's
    // slow heave and pitch modes beside the stiff pressure modes take the decomposition
    // past 1e5.
    let schur = Schur::try_new(jac, 1e-12, 10_000_000).expect("Schur decomposition converges");
    let (mut gain, mut z): (f64, f64) = (0.0, 0.0);
    for ev in schur.complex_eigenvalues().iter() {
        if ev.re < 0.0 {
            gain = gain.max(rk4_gain(ev * dt));
            z = z.max(ev.norm() * dt);
        }
    }
    (gain, z)
}

#[test]
fn substep_chosen_from_the_state_is_stable_along_random_runs() {
    // Random postures (a third of them with joints at their stroke ends) and random
    // commands held for 0.3 s (full either way, neutral or partial): at states sampled
    // along the runs, the substep chosen from the state amplifies no decaying mode.
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let (mut worst, mut largest_z, mut points): (f64, f64, usize) = (0.0, 0.0, 0);
    let mut worst_stretched: f64 = 0.0;
    for trial in 0..24 {
        let mut plant = Plant::new(PlantParams::default()).unwrap();
        let mut q = [0.0; 3];
        for (i, qi) in q.iter_mut().enumerate() {
            let [lo, hi] = plant.linkage().joint_range(i);
            let frac: f64 = if trial % 3 == 0 {
                [0.0, 1.0][rng.random_range(0..2)]
            } else {
                rng.random()
            };
            *qi = lo + (hi - lo) * frac;
        }
        plant.reset(q).unwrap();
        let mut u = [0.0; 3];
        for k in 0..300 {
            if k % 30 == 0 {
                for v in &mut u {
                    *v = match rng.random_range(0..4) {
                        0 => 1.0,
                        1 => -1.0,
                        2 => 0.0,
                        _ => rng.random_range(-1.0..1.0),
                    };
                }
            }
            if k % 10 == 0 {
                let (g, z) = gain_at(&plant, plant.state(), &u, 1.0);
                worst_stretched = worst_stretched.max(gain_at(&plant, plant.state(), &u, 2.0).0);
                worst = worst.max(g);
                largest_z = largest_z.max(z);
                points += 1;
            }
            plant.step(&u).unwrap();
        }
    }
    eprintln!(
        "{points} states: worst RK4 gain {worst:.6}, largest |lambda dt| {largest_z:.2}; at 2x the substep {worst_stretched:.3}"
    );
    assert!(
        worst <= 1.0,
        "a decaying mode is amplified by {worst} per substep"
    );
    // The rule is not arbitrarily conservative: twice the chosen substep amplifies a mode.
    assert!(
        worst_stretched > 1.0,
        "2x the substep is still stable ({worst_stretched})"
    );
}

#[test]
fn substep_is_inside_the_rk4_stability_region() {
    // Each operating point with the substep the plant chooses there (from the state).
    let plant = Plant::new(PlantParams::default()).unwrap();
    let mut worst: f64 = 0.0;
    let mut worst_double: f64 = 0.0;
    let mut fastest: f64 = 0.0;
    let mut fastest_z: f64 = 0.0;
    let (mut dt_min, mut dt_max) = (f64::INFINITY, 0.0f64);
    for (s, u) in operating_points() {
        let dt = plant.control_period() / plant.equal_substeps_at(&s, &u) as f64;
        dt_min = dt_min.min(dt);
        dt_max = dt_max.max(dt);
        let x0 = s.to_vector();
        let f0 = plant.state_derivative(&s, &u);
        let mut jac = SMatrix::<f64, N_STATES, N_STATES>::zeros();
        for j in 0..N_STATES {
            let h = 1e-7 * x0[j].abs().max(1e-3);
            let mut x = x0;
            x[j] += h;
            // The friction modes of the operating point are held (they change only at
            // substep boundaries): the linearisation of one substep's right-hand side.
            let f = plant.state_derivative(&s.with_vector(&x), &u);
            for i in 0..N_STATES {
                jac[(i, j)] = (f[i] - f0[i]) / h;
            }
        }
        // Balance with the states' typical magnitudes (a similarity transform, same
        // eigenvalues): pressures ~1e7 Pa, angles and fractions ~1.
        let scale: [f64; N_STATES] =
            std::array::from_fn(|i| if (6..14).contains(&i) { 1e7 } else { 1.0 });
        for i in 0..N_STATES {
            for j in 0..N_STATES {
                jac[(i, j)] *= scale[j] / scale[i];
            }
        }
        // Up to 1e7 QR iterations: at a few states (joints at their end stops) the free base's
        // slow heave and pitch modes beside the stiff pressure modes take the decomposition
        // past 1e5.
        let schur = Schur::try_new(jac, 1e-12, 10_000_000).expect("Schur decomposition converges");
        for ev in schur.complex_eigenvalues().iter() {
            if ev.re < 0.0 {
                worst = worst.max(rk4_gain(ev * dt));
                worst_double = worst_double.max(rk4_gain(ev * 2.5 * dt));
                fastest = fastest.max(ev.norm());
                fastest_z = fastest_z.max(ev.norm() * dt);
            }
        }
    }
    eprintln!(
        "substeps {:.3}-{:.3} ms: fastest decaying mode {fastest:.0} 1/s, largest |lambda dt| {fastest_z:.2}, worst RK4 gain {worst:.6}; at 2.5x the substep {worst_double:.3}",
        dt_min * 1e3,
        dt_max * 1e3,
    );
    assert!(
        worst <= 1.0,
        "a decaying mode is amplified by {worst} per substep"
    );
    // The check has teeth and the bound is not arbitrarily conservative: 2.5x the substep
    // amplifies a mode at these operating points.
    assert!(
        worst_double > 1.0,
        "2.5x the substep is still stable ({worst_double})"
    );
}

#[test]
fn solution_converges_with_the_chosen_substep() {
    // The same aggressive run with the substeps chosen from the state and with 4x the
    // worst-case number of substeps (fixed) agrees to well below the resolver resolution
    // (0.022 deg).
    let run = |substeps: u32| {
        // 0: chosen from the state.
        let mut p = PlantParams::default();
        p.integrator.substeps = substeps;
        let mut plant = Plant::new(p).unwrap();
        let mut out = Vec::new();
        for k in 0..400 {
            let t = k as f64 * 0.01;
            let u = [
                (2.0 * t).sin(),
                (3.0 * t).cos(),
                if (k / 50) % 2 == 0 { 1.0 } else { -1.0 },
            ];
            plant.step(&u).unwrap();
            out.push(plant.state().mech.q);
        }
        out
    };
    let n = Plant::new(PlantParams::default())
        .unwrap()
        .substep_ceiling();
    let coarse = run(0);
    let fine = run(4 * n);
    let err = coarse
        .iter()
        .zip(&fine)
        .flat_map(|(a, b)| (0..3).map(move |i| (a[i] - b[i]).abs()))
        .fold(0.0, f64::max);
    eprintln!(
        "substeps from the state vs {} fixed: max joint angle difference {:.2e} deg",
        4 * n,
        err.to_degrees()
    );
    assert!(
        err.to_degrees() < 2e-3,
        "max joint angle difference {:.2e} deg",
        err.to_degrees()
    );
    // Measured 5.15e-4 deg (`cargo test --release -p excavator-env --test all numerics:: --
    // --nocapture` at ec05d08): the requirement above is within 4x of it, tighter than a
    // 10x band. From below: the two runs must differ (a substep rule that fell back to
    // the fixed count would compare a run with itself and pass any bound), by no less
    // than a hundredth of the measured difference.
    assert!(
        err.to_degrees() > 5e-6,
        "max joint angle difference {:.2e} deg: the runs barely differ",
        err.to_degrees()
    );
}

#[test]
fn substep_follows_the_stiffest_mode() {
    // A stiffer oil (higher bulk modulus) must get more substeps.
    let base = Plant::new(PlantParams::default())
        .unwrap()
        .substep_ceiling();
    let mut p = PlantParams::default();
    p.hydraulics.bulk_modulus_pa *= 2.0;
    let stiff = Plant::new(p).unwrap().substep_ceiling();
    assert!(
        stiff > base,
        "{stiff} substeps for 2x bulk modulus vs {base}"
    );
}
