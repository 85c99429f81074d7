//! Opt-in timing of the request path inside the server, for benchmarks and profiling
//! (`server/examples/fair_p99.rs`): for each request that a worker served, how long it
//! waited in its queue, how long its handler ran and how long sending its reply took;
//! for each query the zenoh callback answered itself (a refusal), how long that took.
//! Off by default: then each request costs one relaxed atomic load.

use crate::fair::ClientId;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

static ON: AtomicBool = AtomicBool::new(false);
static SAMPLES: Mutex<Vec<Sample>> = Mutex::new(Vec::new());

/// One request's times, s.
#[derive(Debug, Clone)]
pub struct Sample {
    /// Who sent it.
    pub client: ClientId,
    /// The request's id (0 where its header did not decode).
    pub id: u64,
    /// When the zenoh callback received it.
    pub arrived: std::time::Instant,
    /// It went to the heavy queue (a heavy request, or a light one of a client with others
    /// in flight: `transport::sparse`).
    pub heavy: bool,
    /// Answered in the zenoh callback without being queued (a refusal): then only
    /// `reply_s` is set.
    pub refused: bool,
    /// From the callback's push to a worker's pop, s.
    pub queue_s: f64,
    /// The handler (decode, handle, encode), s.
    pub handle_s: f64,
    /// `query.reply(..).wait()`, s.
    pub reply_s: f64,
}

/// Starts (`true`) or stops recording; starting drops what was recorded before.
pub fn enable(on: bool) {
    if on {
        SAMPLES.lock().unwrap_or_else(|p| p.into_inner()).clear();
    }
    ON.store(on, Ordering::Relaxed);
}

/// Whether recording is on.
pub(crate) fn on() -> bool {
    ON.load(Ordering::Relaxed)
}

/// Records one sample (when on).
pub(crate) fn record(s: Sample) {
    if on() {
        SAMPLES.lock().unwrap_or_else(|p| p.into_inner()).push(s);
    }
}

/// The samples recorded since [`enable`]`(true)`, taken out.
pub fn take() -> Vec<Sample> {
    std::mem::take(&mut *SAMPLES.lock().unwrap_or_else(|p| p.into_inner()))
}
