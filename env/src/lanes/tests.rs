//! The lanes' claim, bit for bit: the packed square roots and divisions equal the scalar
//! operations (`to_bits`), on random bit patterns (every class of f64: normal,
//! subnormal, zero, infinite, NaN) and on edge values; `sin_cos_near` is within a few
//! ulps of `sin_cos` next to its base and is `sin_cos` itself farther away.

use super::{div2, root4_div2, sin_cos_near, sqrt2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

/// Edge values: signed zeros, the smallest and largest subnormals and normals, one and its
/// neighbours, the largest finite, infinities and NaN.
fn edges() -> Vec<f64> {
    let mut v = vec![
        0.0,
        f64::from_bits(1),
        f64::from_bits(0x000f_ffff_ffff_ffff),
        f64::MIN_POSITIVE,
        f64::EPSILON,
        0.5,
        1.0,
        f64::from_bits(1.0f64.to_bits() - 1),
        f64::from_bits(1.0f64.to_bits() + 1),
        2.0,
        3.0,
        1e-300,
        1e300,
        f64::MAX,
        f64::INFINITY,
        f64::NAN,
        // Magnitudes of the derivative's operands: pressures^2 + p_lam^2, areas.
        2.5e11,
        1.0025e14,
        1.6e-5,
    ];
    let negatives: Vec<f64> = v.iter().map(|x| -x).collect();
    v.extend(negatives);
    v
}

/// Random f64s: half of them uniform bit patterns (all classes, mostly huge or tiny
/// magnitudes), half of them of ordinary size with random mantissas.
fn randoms(n: usize) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(2002);
    (0..n)
        .map(|i| {
            if i % 2 == 0 {
                f64::from_bits(rng.random())
            } else {
                let m: f64 = rng.random_range(-1.0..1.0);
                m * 10f64.powi(rng.random_range(-20..20))
            }
        })
        .collect()
}

fn same_bits(lane: f64, scalar: f64, what: &str) {
    assert_eq!(
        lane.to_bits(),
        scalar.to_bits(),
        "{what}: lane {lane:e} ({:#018x}) vs scalar {scalar:e} ({:#018x})",
        lane.to_bits(),
        scalar.to_bits()
    );
}

#[test]
fn sqrt2_is_the_scalar_sqrt_bit_for_bit() {
    let mut xs = edges();
    xs.extend(randoms(20_000));
    for pair in xs.chunks_exact(2) {
        let a = black_box([pair[0], pair[1]]);
        let out = sqrt2(a);
        for i in 0..2 {
            same_bits(out[i], black_box(a[i]).sqrt(), &format!("sqrt({:e})", a[i]));
        }
    }
    // Every edge value in either lane, next to every other.
    let e = edges();
    for &x in &e {
        for &y in &e {
            let out = sqrt2(black_box([x, y]));
            same_bits(out[0], black_box(x).sqrt(), &format!("sqrt({x:e})"));
            same_bits(out[1], black_box(y).sqrt(), &format!("sqrt({y:e})"));
        }
    }
}

#[test]
fn div2_is_the_scalar_division_bit_for_bit() {
    let e = edges();
    for &n in &e {
        for &d in &e {
            let out = div2(black_box([n, d]), black_box([d, n]));
            same_bits(
                out[0],
                black_box(n) / black_box(d),
                &format!("{n:e} / {d:e}"),
            );
            same_bits(
                out[1],
                black_box(d) / black_box(n),
                &format!("{d:e} / {n:e}"),
            );
        }
    }
    let xs = randoms(40_000);
    for q in xs.chunks_exact(4) {
        let (n, d) = (black_box([q[0], q[1]]), black_box([q[2], q[3]]));
        let out = div2(n, d);
        for i in 0..2 {
            same_bits(out[i], n[i] / d[i], &format!("{:e} / {:e}", n[i], d[i]));
        }
    }
}

#[test]
fn root4_div2_is_the_orifice_laws_scalar_expression_bit_for_bit() {
    // The orifice flow `num / den4.sqrt().sqrt()` as `Circuit::orifice` writes it, on the
    // operands the derivative feeds it (`den4 = dp^2 + p_lam^2 > 0`) and on edge values.
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    let mut cases: Vec<[f64; 2]> = (0..20_000)
        .map(|_| {
            let dp: f64 = rng.random_range(-4e7..4e7);
            let a: f64 = rng.random_range(0.0..3e-4);
            [0.0311 * a * dp, dp * dp + 2.5e11]
        })
        .collect();
    let e = edges();
    for &x in &e {
        for &y in &e {
            cases.push([x, y]);
        }
    }
    for pair in cases.chunks_exact(2) {
        let num = black_box([pair[0][0], pair[1][0]]);
        let den4 = black_box([pair[0][1], pair[1][1]]);
        let out = root4_div2(num, den4);
        for i in 0..2 {
            same_bits(
                out[i],
                num[i] / den4[i].sqrt().sqrt(),
                &format!("{:e} / ({:e})^(1/4)", num[i], den4[i]),
            );
        }
    }
}

#[test]
fn sin_cos_near_is_within_a_few_ulps_of_sin_cos() {
    // Within 2^-7 of the base the Taylor rotation is used: within 4 ulps of the library
    // `sin_cos` (the library's error and the base's, each below an ulp, and the
    // rotation's rounding); farther away, or at NaN, it is `sin_cos` itself, bit for bit.
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut worst = 0u64;
    for _ in 0..50_000 {
        let q0: f64 = rng.random_range(-3.2..3.2);
        let d: f64 = rng.random_range(-0.0078125..=0.0078125);
        let q = q0 + d;
        let (s, c) = sin_cos_near(q0.sin_cos(), q0, q);
        let (s_ref, c_ref) = q.sin_cos();
        // Near a zero of sin or cos the result comes from a base value of up to 2^-7 more
        // in magnitude, whose own rounding is an ulp of that: errors are counted in ulps
        // of the larger of the result and 2^-7.
        for (x, r) in [(s, s_ref), (c, c_ref)] {
            let scale = r.abs().max(0.0078125);
            let ulp = f64::from_bits(scale.to_bits() + 1) - scale;
            worst = worst.max(((x - r).abs() / ulp).ceil() as u64);
        }
    }
    assert!(worst <= 4, "worst {worst} ulps");
    for (q0, q) in [
        (0.3, 0.3 + 0.0078126),
        (0.3, 0.3 - 0.01),
        (1.0, 2.0),
        (-3.0, 3.0),
        (0.5, f64::NAN),
        (f64::NAN, 0.5),
    ] {
        let (s, c) = sin_cos_near(black_box(q0).sin_cos(), q0, black_box(q));
        let (s_ref, c_ref) = black_box(q).sin_cos();
        same_bits(s, s_ref, &format!("sin near {q0} at {q}"));
        same_bits(c, c_ref, &format!("cos near {q0} at {q}"));
    }
    // At the base itself the rotation is exact: d = 0 gives the base back.
    for q0 in [0.0f64, 0.7, -2.1, 3.1] {
        let base = q0.sin_cos();
        let (s, c) = sin_cos_near(base, q0, q0);
        same_bits(s, base.0, "sin at the base");
        same_bits(c, base.1, "cos at the base");
    }
}
