//! `Batch`: steps and resets of many sessions in one request; each op succeeds or fails on
//! its own. An op runs exactly as the request of its kind does (the same
//! [`Sessions::step_session`] and [`Sessions::reset_session`]).

use crate::fair::{between_slices, ClientId, BATCH_SLICE};
use crate::reply::{err, unknown_session};
use crate::server::Sessions;
use crate::table::Entry;
use excavator_protocol::{BatchOp, BatchResult, ErrorKind, ResponseBody, MAX_MESSAGE_BYTES};
use std::sync::Arc;

/// Batches of at least this many distinct sessions are stepped on all cores.
const PARALLEL_BATCH: usize = 32;

impl Sessions {
    /// One op on the session of `entry`; a success renews the session's idle clock.
    fn run_op(&self, entry: &Entry, op: &BatchOp, now_s: f64) -> BatchResult {
        let r = match op {
            BatchOp::Step { seq, action, .. } => self
                .step_session(entry, *seq, action, now_s)
                .map(BatchResult::Step),
            BatchOp::Reset {
                seq,
                seed,
                scenario_json,
                ..
            } => self
                .reset_session(entry, *seq, *seed, scenario_json.as_deref(), now_s)
                .map(BatchResult::Reset),
        };
        r.unwrap_or_else(BatchResult::Err)
    }

    /// Steps and resets; each op succeeds or fails on its own. Batches of at least
    /// [`PARALLEL_BATCH`] distinct sessions run on all cores, on the persistent worker
    /// pool of the calling thread's class ([`crate::pool::Pools`]). The table is locked once, to
    /// find the sessions; each op then locks only its session.
    pub(crate) fn on_batch(&self, client: &ClientId, ops: &[BatchOp], now_s: f64) -> ResponseBody {
        if ops.len() > self.limits.max_batch {
            return err(
                ErrorKind::BatchTooLarge,
                format!("{} ops, limit {}", ops.len(), self.limits.max_batch),
            );
        }
        let bound = self.bounds.batch(ops);
        if bound > MAX_MESSAGE_BYTES {
            return err(ErrorKind::ReplyTooLarge, format!("the reply to {} ops could take {bound} bytes, more than the {MAX_MESSAGE_BYTES}-byte limit: send fewer ops", ops.len()));
        }
        let entries = self.table.get_many(
            ops.iter().map(|op| match op {
                BatchOp::Step { session, .. } | BatchOp::Reset { session, .. } => session,
            }),
            client,
        );
        let work: Vec<(&BatchOp, Option<Arc<Entry>>)> = ops.iter().zip(entries).collect();
        let run = |(op, e): &(&BatchOp, Option<Arc<Entry>>)| match e {
            Some(e) => self.run_op(e, op, now_s),
            None => BatchResult::Err(unknown_session()),
        };
        let mut distinct: Vec<*const Entry> = work
            .iter()
            .filter_map(|(_, e)| e.as_ref().map(Arc::as_ptr))
            .collect();
        let found = distinct.len();
        distinct.sort_unstable();
        distinct.dedup();
        // Sequential: a session named twice is used twice, in order. The pool is looked up
        // (and started, the first time) only for a batch that can use it.
        let sequential = distinct.len() < found || work.len() < PARALLEL_BATCH;
        let pool = if sequential {
            None
        } else {
            self.pools.for_this_thread()
        };
        // In slices: between two, the worker may serve another client's waiting request
        // (`fair::between_slices`), so a long batch delays it by one slice, not the whole.
        let mut out = Vec::with_capacity(work.len());
        for (k, slice) in work.chunks(BATCH_SLICE).enumerate() {
            if k > 0 {
                between_slices();
            }
            match pool {
                Some(pool) if slice.len() >= PARALLEL_BATCH => {
                    out.extend(pool.run(slice, &run));
                }
                _ => out.extend(slice.iter().map(run)),
            }
        }
        ResponseBody::Batch(out)
    }
}
