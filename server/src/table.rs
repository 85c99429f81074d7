//! The table of sessions: a map from id to an entry behind its own lock, the idle clock of
//! each entry, reclaiming idle sessions after the TTL, and the cap on how many there are.
//!
//! Concurrency: the map is locked only to find, insert or remove an entry; a request then
//! works on its session under that session's lock alone, so requests for different
//! sessions run in parallel and a long request delays only its own session.

use crate::fair::ClientId;
use crate::session::Session;
use excavator_protocol::{ActionMode, SessionId, SessionInfo};
use rand::rngs::StdRng;
use rand::{RngCore, SeedableRng};
use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, TryLockError};

/// What `ListSessions` shows of a session, updated after each of its requests (so the list
/// never waits for a session that is busy).
#[derive(Clone)]
struct Summary {
    scenario: String,
    mode: ActionMode,
    steps: u64,
    seq: u64,
}

/// One table entry: the session under its own lock and what the table reads without it.
pub(crate) struct Entry {
    session: Mutex<Session>,
    summary: Mutex<Summary>,
    /// Server clock of the last request that used the session successfully, s (`f64`
    /// bits).
    last_used: AtomicU64,
    /// The client that created it (its quota, and whom `ListSessions` shows it to).
    owner: ClientId,
}

impl Entry {
    /// An entry for a new session, last used at `now_s`.
    pub(crate) fn new(session: Session, mode: ActionMode, owner: ClientId, now_s: f64) -> Self {
        let summary = Summary {
            scenario: session.lp.episode().scenario().name.clone(),
            mode,
            steps: 0,
            seq: 0,
        };
        Self {
            session: Mutex::new(session),
            summary: Mutex::new(summary),
            last_used: AtomicU64::new(now_s.to_bits()),
            owner,
        }
    }

    /// The session was used successfully at `now_s`: its idle clock starts again (a failed
    /// request does not renew it).
    pub(crate) fn touch(&self, now_s: f64) {
        self.last_used.store(now_s.to_bits(), Ordering::Relaxed);
    }

    fn last_used_s(&self) -> f64 {
        f64::from_bits(self.last_used.load(Ordering::Relaxed))
    }

    fn summary(&self) -> MutexGuard<'_, Summary> {
        self.summary.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Runs `f` on the session under its lock, then updates the summary the list shows.
    pub(crate) fn with<R>(&self, f: impl FnOnce(&mut Session) -> R) -> R {
        // A poisoned session is removed from the table by the request that poisoned it;
        // one still reached through a clone of its entry is unusable.
        let mut s = self.session.lock().unwrap_or_else(|p| p.into_inner());
        let r = f(&mut s);
        let mut m = self.summary();
        m.steps = s.lp.episode().steps() as u64;
        m.seq = s.seq;
        if m.scenario != s.lp.episode().scenario().name {
            m.scenario = s.lp.episode().scenario().name.clone();
        }
        r
    }

    /// [`Self::with`] for a request at `now_s`: a success renews the session's idle clock
    /// ([`Self::touch`]), a failure does not.
    pub(crate) fn renewing<R, E>(
        &self,
        now_s: f64,
        f: impl FnOnce(&mut Session) -> Result<R, E>,
    ) -> Result<R, E> {
        let r = self.with(f);
        if r.is_ok() {
            self.touch(now_s);
        }
        r
    }

    /// What `ListSessions` shows of the session at time `now_s`.
    fn info(&self, id: SessionId, now_s: f64) -> SessionInfo {
        let m = self.summary().clone();
        SessionInfo {
            session: id,
            scenario: m.scenario,
            mode: m.mode,
            steps: m.steps,
            seq: m.seq,
            idle_s: now_s - self.last_used_s(),
        }
    }
}

type Map = HashMap<SessionId, Arc<Entry>>;

/// Why a session could not be inserted.
pub(crate) enum Full {
    /// The table holds its most sessions.
    Server,
    /// The client holds its most sessions.
    Client,
}

/// The sessions of a server. All methods take `&self`: one table is shared by the worker
/// threads.
pub(crate) struct SessionTable {
    map: Mutex<Map>,
    /// Most sessions held at once.
    max_sessions: usize,
    /// Most sessions one client holds at once.
    max_per_client: usize,
    /// Idle sessions are reclaimed after this, s.
    ttl_s: f64,
    /// A lower bound on the oldest `last_used` of the table (f64 bits), so `reclaim` scans
    /// only when something may have expired.
    oldest_use: AtomicU64,
    /// Session ids come from an OS-seeded CSPRNG.
    ids: Mutex<StdRng>,
}

impl SessionTable {
    /// An empty table of at most `max_sessions` sessions, at most `max_per_client` of one
    /// client, each reclaimed after `ttl_s` s idle.
    pub(crate) fn new(max_sessions: usize, max_per_client: usize, ttl_s: f64) -> Self {
        Self {
            map: Mutex::new(HashMap::new()),
            max_sessions,
            max_per_client,
            ttl_s,
            oldest_use: AtomicU64::new(f64::INFINITY.to_bits()),
            ids: Mutex::new(StdRng::from_os_rng()),
        }
    }

    fn lock(&self) -> MutexGuard<'_, Map> {
        // The map is only read and written by HashMap operations, which leave it whole even
        // if a thread panics while holding the lock: a poisoned lock is still a usable map.
        self.map.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Number of live sessions.
    pub(crate) fn len(&self) -> usize {
        self.lock().len()
    }

    /// Whether `owner` may add a session now: `Err` if the table or the client holds its
    /// most.
    pub(crate) fn room_for(&self, owner: &ClientId) -> Result<(), Full> {
        Self::room(&self.lock(), owner, self.max_sessions, self.max_per_client)
    }

    fn room(t: &Map, owner: &ClientId, max: usize, per_client: usize) -> Result<(), Full> {
        if t.len() >= max {
            return Err(Full::Server);
        }
        if t.values().filter(|e| e.owner == *owner).count() >= per_client {
            return Err(Full::Client);
        }
        Ok(())
    }

    /// Inserts a new session's entry under a fresh random id, unless the table or its
    /// owner holds its most sessions.
    pub(crate) fn insert(&self, entry: Entry, now_s: f64) -> Result<SessionId, Full> {
        let mut t = self.lock();
        Self::room(&t, &entry.owner, self.max_sessions, self.max_per_client)?;
        let mut id = [0u8; 16];
        {
            let mut rng = self.ids.lock().unwrap_or_else(|p| p.into_inner());
            loop {
                rng.fill_bytes(&mut id);
                if !t.contains_key(&id) {
                    break;
                }
            }
        }
        t.insert(id, Arc::new(entry));
        self.oldest_use.fetch_min_f64(now_s);
        Ok(id)
    }

    /// The entry of a session of `client`: `None` for an id that is not there or is
    /// another client's (a client that learnt another's session id can neither step,
    /// reset nor close it, and learns nothing from the reply: `UnknownSession` either
    /// way). Its idle clock is renewed by [`Entry::touch`] when the request succeeds, not
    /// here.
    pub(crate) fn get(&self, id: &SessionId, client: &ClientId) -> Option<Arc<Entry>> {
        self.lock().get(id).filter(|e| e.owner == *client).cloned()
    }

    /// The entries of many sessions of `client`, found under one lock of the table (`None`
    /// for an id it does not own, as [`Self::get`]).
    pub(crate) fn get_many<'a>(
        &self,
        ids: impl Iterator<Item = &'a SessionId>,
        client: &ClientId,
    ) -> Vec<Option<Arc<Entry>>> {
        let t = self.lock();
        ids.map(|id| t.get(id).filter(|e| e.owner == *client).cloned())
            .collect()
    }

    /// Removes a session of `client`; whether it was there (and its).
    pub(crate) fn remove(&self, id: &SessionId, client: &ClientId) -> bool {
        let mut t = self.lock();
        if t.get(id).is_some_and(|e| e.owner == *client) {
            t.remove(id);
            return true;
        }
        false
    }

    /// Removes the sessions whose lock a panicking handler poisoned (their state may be
    /// half-updated); returns how many.
    pub(crate) fn close_poisoned(&self) -> usize {
        let mut t = self.lock();
        let before = t.len();
        t.retain(|_, e| !e.session.is_poisoned());
        before - t.len()
    }

    /// What `ListSessions` shows `owner` of its sessions at time `now_s`, in no order.
    pub(crate) fn infos(&self, owner: &ClientId, now_s: f64) -> Vec<SessionInfo> {
        let entries: Vec<(SessionId, Arc<Entry>)> = self
            .lock()
            .iter()
            .filter(|(_, e)| e.owner == *owner)
            .map(|(id, e)| (*id, e.clone()))
            .collect();
        entries.iter().map(|(id, e)| e.info(*id, now_s)).collect()
    }

    /// A session's sequence number.
    pub(crate) fn seq_of(&self, id: &SessionId) -> Option<u64> {
        let e = self.lock().get(id).cloned()?;
        let seq = e.summary().seq;
        Some(seq)
    }

    /// Whether the map's lock is free now.
    pub(crate) fn is_unlocked(&self) -> bool {
        self.map.try_lock().is_ok()
    }

    /// Drops sessions idle for longer than the TTL at time `now_s`; returns how many. A
    /// session in use (its lock held by a request) is kept whatever its clock. Never
    /// panics, whatever other threads did to the locks.
    pub(crate) fn reclaim(&self, now_s: f64) -> usize {
        let ttl = self.ttl_s;
        if now_s - f64::from_bits(self.oldest_use.load(Ordering::Relaxed)) <= ttl {
            return 0;
        }
        let mut t = self.lock();
        let before = t.len();
        t.retain(|_, e| {
            now_s - e.last_used_s() <= ttl
                || matches!(e.session.try_lock(), Err(TryLockError::WouldBlock))
        });
        let oldest = t
            .values()
            .map(|e| e.last_used_s())
            .fold(f64::INFINITY, f64::min);
        self.oldest_use.store(oldest.to_bits(), Ordering::Relaxed);
        before - t.len()
    }
}

/// `fetch_min` for an `f64` stored as bits.
trait FetchMinF64 {
    fn fetch_min_f64(&self, x: f64);
}

impl FetchMinF64 for AtomicU64 {
    fn fetch_min_f64(&self, x: f64) {
        let _ = self.fetch_update(Ordering::Relaxed, Ordering::Relaxed, |b| {
            (x < f64::from_bits(b)).then_some(x.to_bits())
        });
    }
}
