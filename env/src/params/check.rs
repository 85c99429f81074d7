//! The declaration of every field's range (public: [`crate::task::SCENARIO_RANGES`] and
//! the sections' validation use it) and the one check that every section's
//! validation uses: a value against its declared [`Range`] (ends, unit, and its source or
//! "admissible: why"), and the [`ParamError`] naming the field and its range when it does
//! not lie in it.

use crate::error::ParamError;

/// One end of a [`Range`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum End {
    /// No bound on this side (the value must still be finite).
    Unbounded,
    /// The bound itself is outside the range.
    Open(f64),
    /// The bound itself is inside the range.
    Closed(f64),
}

/// The declared range of a field: the finite values between two ends, in `unit`, with
/// `why` (its source, or "admissible: " and the reason a range no source gives).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    lo: End,
    hi: End,
    unit: &'static str,
    why: &'static str,
}

/// A number as messages write it: plain in [1e-3, 1e7), else in exponent form.
fn num(v: f64) -> String {
    if v == 0.0 || (1e-3..1e7).contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

impl Range {
    /// The finite values from `lo` to `hi` in `unit`; `why` is the range's source or
    /// "admissible: why".
    pub const fn new(lo: End, hi: End, unit: &'static str, why: &'static str) -> Self {
        Self { lo, hi, unit, why }
    }

    /// `(0, hi]` in `unit`.
    pub const fn positive(hi: f64, unit: &'static str, why: &'static str) -> Self {
        Self::new(End::Open(0.0), End::Closed(hi), unit, why)
    }

    /// `[0, hi]` in `unit`.
    pub const fn up_to(hi: f64, unit: &'static str, why: &'static str) -> Self {
        Self::new(End::Closed(0.0), End::Closed(hi), unit, why)
    }

    /// `[lo, hi]` in `unit`.
    pub const fn closed(lo: f64, hi: f64, unit: &'static str, why: &'static str) -> Self {
        Self::new(End::Closed(lo), End::Closed(hi), unit, why)
    }

    /// The lower end.
    pub fn lo(&self) -> End {
        self.lo
    }

    /// The upper end.
    pub fn hi(&self) -> End {
        self.hi
    }

    /// The unit.
    pub fn unit(&self) -> &'static str {
        self.unit
    }

    /// The source, or "admissible: why".
    pub fn why(&self) -> &'static str {
        self.why
    }

    /// Whether `v` is finite and within both ends.
    pub fn contains(&self, v: f64) -> bool {
        let above = match self.lo {
            End::Unbounded => true,
            End::Open(lo) => v > lo,
            End::Closed(lo) => v >= lo,
        };
        let below = match self.hi {
            End::Unbounded => true,
            End::Open(hi) => v < hi,
            End::Closed(hi) => v <= hi,
        };
        v.is_finite() && above && below
    }

    /// The interval, e.g. `(0, 100]`.
    pub fn interval(&self) -> String {
        let lo = match self.lo {
            End::Unbounded => "(-inf".to_string(),
            End::Open(v) => format!("({}", num(v)),
            End::Closed(v) => format!("[{}", num(v)),
        };
        let hi = match self.hi {
            End::Unbounded => "inf)".to_string(),
            End::Open(v) => format!("{})", num(v)),
            End::Closed(v) => format!("{}]", num(v)),
        };
        format!("{lo}, {hi}")
    }

    /// What a value outside is told: `must be in [lo, hi] unit (why)`.
    pub fn describe(&self) -> String {
        let unit = if self.unit.is_empty() {
            String::new()
        } else {
            format!(" {}", self.unit)
        };
        format!(
            "must be finite and in {}{unit} ({})",
            self.interval(),
            self.why
        )
    }
}

/// The range of every flow passage's area (orifices, bypasses, feeds, lines), m^2.
pub(crate) const PASSAGE_AREA: Range = Range::closed(
    1e-8,
    1e-2,
    "m^2",
    "admissible: 0.01 mm^2 to 100 cm^2; the class's passages are 0.2-3 cm^2",
);

/// The range of a bypass residual: the fraction of a centre bypass's area left open at
/// full stroke, 1.
pub(crate) const BYPASS_RESIDUAL: Range = Range::new(
    End::Open(0.0),
    End::Open(1.0),
    "1",
    "admissible: a fraction of the bypass area left open at full stroke",
);

/// The range of every circuit pressure setting (reliefs, cut-offs, standby), Pa.
pub(crate) const CIRCUIT_PRESSURE: Range = Range::closed(
    1e3,
    1e8,
    "Pa",
    "admissible: 10 mbar to 1,000 bar; the main relief cracks at 34.3 MPa (CAT 320C)",
);

std::thread_local! {
    /// The checks seen while [`declared`] runs a validation.
    static SEEN: std::cell::RefCell<Option<Vec<(String, Range)>>> =
        const { std::cell::RefCell::new(None) };
}

/// Every `(field, range)` that `validate` checks, in order: the declaration as validation
/// uses it (for a validation that passes, every field it checks; one that fails stops at
/// its first error). For tests and generated documentation.
pub fn declared<T>(validate: impl FnOnce() -> T) -> Vec<(String, Range)> {
    SEEN.with(|s| *s.borrow_mut() = Some(Vec::new()));
    validate();
    SEEN.with(|s| s.borrow_mut().take().unwrap_or_default())
}

/// Declares `field`'s `range` without a value to check: for an optional field that is
/// absent (`line.attack_deg` = `None`) or the generic entry of a list of any length
/// (`profile_m[i][0]`), so that [`declared`] lists it where validation would check it.
pub(crate) fn declare(field: &str, range: Range) {
    SEEN.with(|s| {
        if let Some(v) = s.borrow_mut().as_mut() {
            v.push((field.to_string(), range));
        }
    });
}

/// `field` = `value` must lie in `range`: the error names the field, the value and the
/// range (ends, unit, source).
pub(crate) fn check(field: &str, value: f64, range: Range) -> Result<(), ParamError> {
    declare(field, range);
    if range.contains(value) {
        Ok(())
    } else {
        Err(ParamError::NonPhysical {
            field: field.to_string(),
            value,
            reason: range.describe(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_value_outside_is_told_the_range_its_unit_and_source() {
        let r = Range::positive(100.0, "m/s^2", "admissible: up to 10 g");
        assert!(r.contains(9.81) && r.contains(100.0));
        assert!(!r.contains(0.0) && !r.contains(1e9) && !r.contains(f64::NAN));
        let e = check("mechanics.gravity_mps2", 1e9, r).unwrap_err();
        assert_eq!(
            e.to_string(),
            "invalid parameter `mechanics.gravity_mps2` = 1000000000: must be finite and in \
             (0, 100] m/s^2 (admissible: up to 10 g)"
        );
        let tiny = Range::closed(1e-4, 1.0, "m", "admissible: x");
        assert!(tiny.describe().contains("[1e-4, 1] m"));
    }
}
