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
    /// Most sessions one client holds at once (WIRE.md, "Clients"). Default 256: a quarter
    /// of the server's 1,024, so that one client cannot take them all.
    pub max_sessions_per_client: usize,
    /// Most requests of one client queued or running at once, both queues together.
    /// Default 32: half the heavy queue, so that one client's flood leaves room for
    /// others (and the Python vector env's 32 creates in flight fit).
    pub max_in_flight_per_client: usize,
    /// Requests waiting in the light queue at most (spec, step, close, list, small
    /// batches). Default 1,024.
    pub light_queue: usize,
    /// Requests waiting in the heavy queue at most (create, reset, large batches).
    /// Default 64.
    pub heavy_queue: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_sessions: 1024,
            max_batch: 1024,
            session_ttl_s: 300.0,
            residual: Residual::default(),
            admission: AdmissionLimits::default(),
            max_sessions_per_client: 256,
            max_in_flight_per_client: 32,
            light_queue: 1024,
            heavy_queue: 64,
        }
    }
}
