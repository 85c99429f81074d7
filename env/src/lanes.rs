//! Two-lane square roots and divisions for the derivative's hot path.
//!
//! Square root and division are the most expensive operations of the right-hand side,
//! and on x86-64 the packed SSE2 forms (`sqrtpd`, `divpd`) cost about what the scalar ones
//! do, so independent pairs are evaluated together. IEEE 754 square root and division are
//! correctly rounded in either form: the results are bit-identical to the scalar
//! operations on every target (other targets use the scalar operations).

/// `[a[0].sqrt(), a[1].sqrt()]`.
#[inline(always)]
pub(crate) fn sqrt2(a: [f64; 2]) -> [f64; 2] {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_loadu_pd, _mm_sqrt_pd, _mm_storeu_pd};
        let mut out = [0.0; 2];
        // SAFETY: SSE2 is part of the x86-64 baseline; the loads and stores are of two
        // f64 inside the arrays.
        unsafe { _mm_storeu_pd(out.as_mut_ptr(), _mm_sqrt_pd(_mm_loadu_pd(a.as_ptr()))) };
        out
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        [a[0].sqrt(), a[1].sqrt()]
    }
}

/// `[n[0] / d[0], n[1] / d[1]]`.
#[inline(always)]
pub(crate) fn div2(n: [f64; 2], d: [f64; 2]) -> [f64; 2] {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_div_pd, _mm_loadu_pd, _mm_storeu_pd};
        let mut out = [0.0; 2];
        // SAFETY: as in `sqrt2`.
        unsafe {
            _mm_storeu_pd(
                out.as_mut_ptr(),
                _mm_div_pd(_mm_loadu_pd(n.as_ptr()), _mm_loadu_pd(d.as_ptr())),
            )
        };
        out
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        [n[0] / d[0], n[1] / d[1]]
    }
}

/// Sine and cosine of `q` from those of a nearby angle `q0` (`base`): the rotation by
/// `d = q - q0` with `sin d` and `cos d - 1` from their Taylor series, which for
/// |d| <= 2^-7 are exact to below half an ulp (first omitted terms `d^7 / 7!` and
/// `d^8 / 8!`, < 5e-17 and < 4e-22 relative). Farther away (joint rates above
/// ~15 rad/s over a substep) the library `sin_cos` is used. The result is within a few
/// ulps of `q.sin_cos()`.
#[inline(always)]
pub(crate) fn sin_cos_near(base: (f64, f64), q0: f64, q: f64) -> (f64, f64) {
    let d = q - q0;
    if d.is_nan() || d.abs() > 0.0078125 {
        return q.sin_cos();
    }
    let d2 = d * d;
    let sd = d + d * d2 * (-1.0 / 6.0 + d2 * (1.0 / 120.0));
    let cm = d2 * (-0.5 + d2 * (1.0 / 24.0 + d2 * (-1.0 / 720.0)));
    let (s, c) = base;
    (s + (s * cm + c * sd), c + (c * cm - s * sd))
}

/// `num / den4^(1/4)` lane by lane: two orifice flows from their
/// [`crate::hydraulics::Circuit::orifice_split`] parts.
#[inline(always)]
pub(crate) fn root4_div2(num: [f64; 2], den4: [f64; 2]) -> [f64; 2] {
    div2(num, sqrt2(sqrt2(den4)))
}

#[cfg(test)]
mod tests;
