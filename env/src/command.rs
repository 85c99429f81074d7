//! The valve command, validated once.
//!
//! A [`Command`] is three valve commands (boom, arm, bucket), each finite and within
//! [-1, 1]. [`Command::new`] is the one place an action is checked: the plant
//! ([`crate::Plant::step`]), the task ([`crate::task::Episode::step`]), the closed loop
//! of the baselines and, through them, the server build one and pass it on, so nothing
//! is checked twice on the way to the plant.

use crate::error::CommandError;
use crate::params::LINK_NAMES;

/// Valve commands (boom, arm, bucket), each finite and within [-1, 1]: positive extends
/// the cylinder, 1 is the full pilot pressure.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command([f64; 3]);

impl Command {
    /// All three valves at neutral.
    pub const NEUTRAL: Self = Self([0.0; 3]);

    /// Checks the valve commands `u` (boom, arm, bucket) in WIRE.md's order: first every
    /// element for finiteness (the first that is not finite is
    /// [`CommandError::NonFinite`]), then every element for the range [-1, 1] (the first
    /// outside is [`CommandError::OutOfRange`]); so `[2, NaN, 0]` is `NonFinite`.
    #[inline]
    pub fn new(u: [f64; 3]) -> Result<Self, CommandError> {
        if let Some(i) = u.iter().position(|v| !v.is_finite()) {
            return Err(CommandError::NonFinite {
                link: LINK_NAMES[i],
                value: u[i],
            });
        }
        if let Some(i) = u.iter().position(|v| v.abs() > 1.0) {
            return Err(CommandError::OutOfRange {
                link: LINK_NAMES[i],
                value: u[i],
            });
        }
        Ok(Self(u))
    }

    /// The valve commands (boom, arm, bucket).
    #[inline]
    pub fn values(&self) -> &[f64; 3] {
        &self.0
    }
}

impl TryFrom<[f64; 3]> for Command {
    type Error = CommandError;

    fn try_from(u: [f64; 3]) -> Result<Self, CommandError> {
        Self::new(u)
    }
}

impl From<Command> for [f64; 3] {
    fn from(c: Command) -> Self {
        c.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accepts_the_closed_range_and_keeps_the_values() {
        let u = [1.0, -1.0, 0.25];
        assert_eq!(Command::new(u).unwrap().values(), &u);
        assert_eq!(<[f64; 3]>::from(Command::NEUTRAL), [0.0; 3]);
    }

    #[test]
    fn names_the_first_bad_link_non_finite_first_with_the_messages_of_the_wire() {
        let e = Command::new([0.0, 1.5, -3.0]).unwrap_err();
        assert_eq!(e.to_string(), "command for arm is 1.5, outside [-1, 1]");
        // Non-finite wins over out of range, whatever their order (WIRE.md).
        let e = Command::new([2.0, f64::NAN, 0.0]).unwrap_err();
        assert_eq!(e.to_string(), "command for arm is not finite (NaN)");
        let e = Command::new([f64::INFINITY, 2.0, 0.0]).unwrap_err();
        assert_eq!(e.to_string(), "command for boom is not finite (inf)");
        let e = Command::try_from([0.0, 0.0, -1.000001]).unwrap_err();
        assert_eq!(
            e,
            CommandError::OutOfRange {
                link: "bucket",
                value: -1.000001
            }
        );
    }
}
