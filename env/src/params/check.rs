//! The one check that every section's validation uses: a value against the range it must
//! lie in, and the [`ParamError`] naming the field when it does not.

use crate::error::ParamError;

/// One end of a [`Range`].
#[derive(Debug, Clone, Copy)]
pub(crate) enum End {
    /// No bound on this side (the value must still be finite).
    Unbounded,
    /// The bound itself is outside the range.
    Open(f64),
    /// The bound itself is inside the range.
    Closed(f64),
}

/// The finite values between two ends, with what a value outside is told.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Range {
    lo: End,
    hi: End,
    reason: &'static str,
}

impl Range {
    /// Any finite value.
    pub(crate) const FINITE: Self = Self::new(End::Unbounded, End::Unbounded, "must be finite");
    /// Finite and > 0.
    pub(crate) const POSITIVE: Self =
        Self::new(End::Open(0.0), End::Unbounded, "must be finite and > 0");
    /// Finite and >= 0.
    pub(crate) const NON_NEGATIVE: Self =
        Self::new(End::Closed(0.0), End::Unbounded, "must be finite and >= 0");
    /// In (0, 1).
    pub(crate) const FRACTION: Self =
        Self::new(End::Open(0.0), End::Open(1.0), "must be in (0, 1)");

    /// The finite values from `lo` to `hi`; `reason` says so in the error.
    pub(crate) const fn new(lo: End, hi: End, reason: &'static str) -> Self {
        Self { lo, hi, reason }
    }

    /// Whether `v` is finite and within both ends.
    pub(crate) fn contains(&self, v: f64) -> bool {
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
}

/// `field` = `value` must lie in `range`: the error names the field, the value and the
/// range's reason.
pub(crate) fn check(field: &str, value: f64, range: Range) -> Result<(), ParamError> {
    require(range.contains(value), field, value, range.reason)
}

/// `field` = `value` is refused with `reason` unless `ok`: for the one condition that is
/// not a range of the field's own value (it couples two fields through a function).
pub(crate) fn require(
    ok: bool,
    field: &str,
    value: f64,
    reason: &'static str,
) -> Result<(), ParamError> {
    if ok {
        Ok(())
    } else {
        Err(ParamError::NonPhysical {
            field: field.to_string(),
            value,
            reason,
        })
    }
}
