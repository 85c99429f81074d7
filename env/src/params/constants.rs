//! Link indices and names, and the physical constants.

/// Index of the boom in per-link arrays.
pub const BOOM: usize = 0;
/// Index of the arm in per-link arrays.
pub const ARM: usize = 1;
/// Index of the bucket in per-link arrays.
pub const BUCKET: usize = 2;
/// Link names in array order, used in messages and CSV headers.
pub const LINK_NAMES: [&str; 3] = ["boom", "arm", "bucket"];

/// Standard gravity, m/s^2.
pub const GRAVITY: f64 = 9.80665;
/// Atmospheric pressure, Pa (absolute). Pressures in this crate are gauge, tank = 0.
pub const P_ATM: f64 = 101_325.0;
