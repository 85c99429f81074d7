//! Rigid-body mechanics against physics: energy conservation, mass matrix consistency,
//! gravity as the gradient of potential energy.

use excavator_env::mechanics::RigidFront;
use excavator_env::params::MechanicsParams;
use excavator_env::{Plant, PlantParams};

fn passive_params() -> PlantParams {
    let mut p = PlantParams::default();
    p.switches.hydraulics = false;
    p.switches.friction = false;
    p.switches.end_stops = false;
    // The front's own energy: the base fixed (the machine's, with the base free on its
    // undamped track contact, is `tests/tipping.rs`'s).
    p.switches.base_pitch = false;
    p.soil = None;
    p
}

#[test]
fn passive_front_conserves_energy_over_10_s() {
    // Hydraulics, friction and stops off: a triple pendulum released from a raised
    // posture. Total energy must stay constant to 1e-6 of the energy exchanged (the
    // largest kinetic energy reached), a stricter measure than |E| itself.
    let mut plant = Plant::new(passive_params()).unwrap();
    plant
        .reset([35f64.to_radians(), 40f64.to_radians(), 30f64.to_radians()])
        .unwrap();
    let front = plant.front().clone();
    let s0 = plant.state().mech;
    let (k0, v0) = front.energy(&s0.q, &s0.qd);
    let e0 = k0 + v0;
    let mut max_ke: f64 = 0.0;
    let mut max_dev: f64 = 0.0;
    for _ in 0..1000 {
        plant.step(&[0.0; 3]).unwrap();
        let m = plant.state().mech;
        let (k, v) = front.energy(&m.q, &m.qd);
        max_ke = max_ke.max(k);
        max_dev = max_dev.max((k + v - e0).abs());
    }
    assert!(
        max_ke > 1e4,
        "the front must actually swing (max KE {max_ke} J)"
    );
    let rel = max_dev / max_ke;
    eprintln!(
        "passive energy: max deviation {max_dev:.3e} J, max KE {max_ke:.3e} J, relative {rel:.3e}"
    );
    assert!(
        rel < 1e-6,
        "energy drift {max_dev} J over max KE {max_ke} J: {rel:e}"
    );
    // Regression band, about 10x the measured drift: 4.27e-8 (8.6e-3 J of 2.01e5 J) by
    // `cargo test --release -p excavator-env --test all mechanics:: -- --nocapture` at ec05d08;
    // a 10x worse integrator fails here although it still meets the 1e-6 requirement.
    assert!(
        rel < 5e-7,
        "energy drift {rel:e}: over 10x the measured 4.27e-8"
    );
}

#[test]
fn mass_matrix_matches_kinetic_energy_and_is_positive_definite() {
    let front = RigidFront::new(&MechanicsParams {
        payload_kg: 500.0,
        ..Default::default()
    });
    let mut seed = 1u64;
    let mut rnd = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    for _ in 0..200 {
        let q = [rnd() * 1.0, 1.2 + rnd(), 1.0 + rnd() * 1.5];
        let qd = [rnd(), rnd(), rnd()];
        let m = front.joint_mass_matrix(&q);
        assert!((m - m.transpose()).norm() < 1e-9 * m.norm());
        assert!(
            m.cholesky().is_some(),
            "mass matrix not positive definite at {q:?}"
        );
        let v = nalgebra::Vector3::from(qd);
        let ke_m = 0.5 * (v.transpose() * m * v)[0];
        let (ke, _) = front.energy(&q, &qd);
        assert!(
            (ke - ke_m).abs() < 1e-9 * ke.max(1.0),
            "KE {ke} vs 1/2 qd' M qd {ke_m}"
        );
    }
}

#[test]
fn gravity_torque_is_gradient_of_potential_energy() {
    let front = RigidFront::new(&MechanicsParams::default());
    for q in [[0.3, 1.0, 0.8], [-0.4, 0.4, 2.0], [0.8, 2.4, -0.3]] {
        let g = front.gravity_torques(&q);
        for i in 0..3 {
            let h = 1e-6;
            let mut a = q;
            let mut b = q;
            a[i] += h;
            b[i] -= h;
            let d = (front.energy(&a, &[0.0; 3]).1 - front.energy(&b, &[0.0; 3]).1) / (2.0 * h);
            assert!(
                (d - g[i]).abs() < 1e-4 * g[i].abs().max(1.0),
                "joint {i}: dV/dq {d} vs {}",
                g[i]
            );
        }
    }
}

#[test]
fn front_matches_the_paper_totals() {
    // Lee & Chang 2002: manipulator length 10.06 m, boom + arm + bucket 2.67 t.
    let p = MechanicsParams::default();
    let front = RigidFront::new(&p);
    let total_len: f64 = front.lengths().iter().sum();
    assert!((total_len - 10.06).abs() < 1e-9);
    assert!((front.total_mass() - 2670.0).abs() < 1e-9);
}
