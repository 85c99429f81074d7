//! The server's limits: how many sessions, how large a batch, how long an idle session
//! lives, what a residual action means and what one scenario may cost.

use crate::admission::AdmissionLimits;
use excavator_baselines::Residual;

/// Server limits.
#[derive(Debug, Clone, PartialEq)]
pub struct Limits {
    /// Most sessions held at once.
    pub max_sessions: usize,
    /// Most ops in one batch.
    pub max_batch: usize,
    /// Idle sessions are reclaimed after this, s. Default 300.
    pub session_ttl_s: f64,
    /// What a residual-mode action does on top of TDCSA-ISS and how large +/-1 is. Default
    /// [`Residual::default`]: the tracked reference tip moved by up to 2 cm along the line's
    /// normal and along the line, and the attack angle turned by up to 0.5 deg.
    pub residual: Residual,
    /// What one scenario may cost.
    pub admission: AdmissionLimits,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_sessions: 1024,
            max_batch: 1024,
            session_ttl_s: 300.0,
            residual: Residual::default(),
            admission: AdmissionLimits::default(),
        }
    }
}
