//! Fair shares between clients: who a request comes from ([`ClientId`]), how many of a
//! client's requests are in flight at once ([`InFlight`]), and the queues that serve the
//! waiting requests round-robin between clients ([`FairQueue`]).
//!
//! zenoh 1.10 tells a queryable nothing stable about its querier: `Query::source_info` is
//! behind zenoh's `unstable` feature and is set by the querier itself, and the
//! authenticated user of a link is not attached to the queries that cross it. A client
//! therefore identifies itself in the query's attachment (WIRE.md, "Clients"): the
//! reference clients send a random secret of their own (`secret:` and 64 hex digits),
//! and the server names the client by the secret's SHA-256 ([`ClientId::from_attachment`]),
//! so that knowing a client's sessions, its zenoh id or any label it uses does not make
//! one that client. A plain name is still accepted (a label anyone may send). The
//! server-wide limits (`max_sessions`, the queue sizes) bound what a client that takes
//! many identities can hold.

use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Condvar, Mutex};

/// Longest client name, bytes (a longer attachment is cut to it).
pub const MAX_CLIENT_ID_BYTES: usize = 64;

/// The prefix of an attachment that carries a client secret (WIRE.md, "Clients").
pub const SECRET_PREFIX: &str = "secret:";

/// How many hexadecimal digits a client secret has: at least 32 (128 bits), at most 128.
pub const SECRET_HEX_DIGITS: std::ops::RangeInclusive<usize> = 32..=128;

/// Who sent a request: a client secret's hash, a name, or [`ClientId::anonymous`] (every
/// request without an attachment, and the in-process API, share that one client's quotas).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct ClientId(Who);

/// A [`ClientId`]'s two kinds: never equal to each other, so no name is a key's id.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
enum Who {
    /// A name anyone may send (the anonymous client: the empty name).
    Named(Vec<u8>),
    /// The first 16 bytes of the SHA-256 of a client secret: only who knows the secret
    /// is this client.
    Keyed([u8; 16]),
}

impl Default for ClientId {
    fn default() -> Self {
        Self::anonymous()
    }
}

impl ClientId {
    /// The client of requests that name none.
    pub fn anonymous() -> Self {
        Self(Who::Named(Vec::new()))
    }

    /// The client named by `bytes` (at most [`MAX_CLIENT_ID_BYTES`] of them are kept): a
    /// label, which anyone who knows it can send.
    pub fn from_bytes(bytes: &[u8]) -> Self {
        Self(Who::Named(
            bytes[..bytes.len().min(MAX_CLIENT_ID_BYTES)].to_vec(),
        ))
    }

    /// The client of a query's attachment: `secret:` and 32 to 128 hexadecimal digits
    /// ([`SECRET_PREFIX`]) names the client by the secret's SHA-256, so that it cannot be
    /// borrowed by one who knows its sessions or its name; anything else is a name
    /// ([`Self::from_bytes`]). A malformed secret is an error (the query is refused, not
    /// taken for a name).
    pub fn from_attachment(bytes: &[u8]) -> Result<Self, String> {
        use sha2::Digest;
        let Some(secret) = bytes.strip_prefix(SECRET_PREFIX.as_bytes()) else {
            return Ok(Self::from_bytes(bytes));
        };
        if !SECRET_HEX_DIGITS.contains(&secret.len()) || !secret.iter().all(u8::is_ascii_hexdigit) {
            return Err(format!(
                "the attachment's client secret has {} bytes: `{SECRET_PREFIX}` must be followed by {} to {} hexadecimal digits",
                secret.len(),
                SECRET_HEX_DIGITS.start(),
                SECRET_HEX_DIGITS.end()
            ));
        }
        let digest = sha2::Sha256::digest(secret.to_ascii_lowercase());
        let mut id = [0u8; 16];
        id.copy_from_slice(&digest[..16]);
        Ok(Self(Who::Keyed(id)))
    }

    /// The attachment text of a client secret (`secret:` and the secret's hex digits).
    pub fn secret_attachment(secret: &[u8; 32]) -> String {
        let hex: String = secret.iter().map(|b| format!("{b:02x}")).collect();
        format!("{SECRET_PREFIX}{hex}")
    }
}

impl std::fmt::Display for ClientId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.0 {
            Who::Named(n) if n.is_empty() => write!(f, "anonymous"),
            Who::Named(n) => match std::str::from_utf8(n) {
                Ok(s) if s.chars().all(|c| c.is_ascii_graphic()) => write!(f, "{s}"),
                _ => n.iter().try_for_each(|b| write!(f, "{b:02x}")),
            },
            Who::Keyed(k) => {
                write!(f, "key:")?;
                k.iter().try_for_each(|b| write!(f, "{b:02x}"))
            }
        }
    }
}

/// The requests in flight (queued or running) of each client, capped per client.
#[derive(Debug)]
pub struct InFlight {
    max: usize,
    counts: Arc<Mutex<HashMap<ClientId, usize>>>,
}

/// One request in flight; dropping it (after the reply is sent) frees its place.
#[derive(Debug)]
pub struct Permit {
    client: ClientId,
    counts: Arc<Mutex<HashMap<ClientId, usize>>>,
    held: usize,
}

impl InFlight {
    /// At most `max` requests in flight per client.
    pub fn new(max: usize) -> Self {
        Self {
            max,
            counts: Arc::default(),
        }
    }

    /// A place for one more request of `client`, or `None` if it has `max` in flight.
    pub fn try_acquire(&self, client: &ClientId) -> Option<Permit> {
        let mut c = self.counts.lock().unwrap_or_else(|p| p.into_inner());
        let n = c.entry(client.clone()).or_insert(0);
        if *n >= self.max {
            return None;
        }
        *n += 1;
        Some(Permit {
            client: client.clone(),
            counts: self.counts.clone(),
            held: *n,
        })
    }

    /// Requests of `client` in flight now.
    pub fn of(&self, client: &ClientId) -> usize {
        let c = self.counts.lock().unwrap_or_else(|p| p.into_inner());
        c.get(client).copied().unwrap_or(0)
    }
}

impl Permit {
    /// Requests of its client in flight when this place was taken, this one included.
    pub fn held(&self) -> usize {
        self.held
    }
}

impl Drop for Permit {
    fn drop(&mut self) {
        let mut c = self.counts.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(n) = c.get_mut(&self.client) {
            *n -= 1;
            if *n == 0 {
                c.remove(&self.client);
            }
        }
    }
}

struct QueueState<T> {
    /// Each client's waiting requests, oldest first.
    waiting: HashMap<ClientId, VecDeque<T>>,
    /// The clients with waiting requests, in the order they are served next.
    turn: VecDeque<ClientId>,
    len: usize,
    closed: bool,
}

/// A bounded queue served round-robin between clients: [`FairQueue::pop`] takes the
/// oldest request of the client whose turn it is, then that client goes to the back of
/// the line. A request of a client therefore waits for at most one request of each other
/// client with requests waiting (and for the ones already running), however many those
/// have queued.
pub struct FairQueue<T> {
    state: Mutex<QueueState<T>>,
    ready: Condvar,
    capacity: usize,
}

impl<T> FairQueue<T> {
    /// An empty queue of at most `capacity` waiting requests.
    pub fn new(capacity: usize) -> Self {
        Self {
            state: Mutex::new(QueueState {
                waiting: HashMap::new(),
                turn: VecDeque::new(),
                len: 0,
                closed: false,
            }),
            ready: Condvar::new(),
            capacity,
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, QueueState<T>> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Queues `item` of `client`. A full queue makes room by fair share: if another
    /// client has at least two more requests waiting than `client` would have without
    /// this one, the newest waiting request of the client with the most is taken out and
    /// handed back as `Ok(Some(..))` (the caller refuses it: its client is the one over
    /// its share), and `item` is queued. Otherwise a full or closed queue gives `item`
    /// back (`Err`). So a client that keeps at most one request waiting is never refused
    /// while some other client has two or more waiting, however many clients fill the
    /// queue (FQ-CoDel's drop from the fattest flow, RFC 8290), and the queue never holds
    /// more than its capacity.
    pub fn push(&self, client: &ClientId, item: T) -> Result<Option<T>, T> {
        let mut s = self.lock();
        if s.closed {
            return Err(item);
        }
        let mut evicted = None;
        if s.len >= self.capacity {
            let mine = s.waiting.get(client).map_or(0, VecDeque::len);
            let fattest = s
                .waiting
                .iter()
                .max_by_key(|(_, q)| q.len())
                .map(|(c, q)| (c.clone(), q.len()));
            match fattest {
                Some((f, n)) if mine + 1 < n => {
                    let q = s.waiting.get_mut(&f).expect("the fattest waits");
                    evicted = q.pop_back();
                    if q.is_empty() {
                        s.waiting.remove(&f);
                        s.turn.retain(|c| c != &f);
                    }
                    s.len -= 1;
                }
                _ => return Err(item),
            }
        }
        let q = s.waiting.entry(client.clone()).or_default();
        q.push_back(item);
        if q.len() == 1 {
            s.turn.push_back(client.clone());
        }
        s.len += 1;
        drop(s);
        self.ready.notify_one();
        Ok(evicted)
    }

    /// The next request, round-robin between clients; waits for one. `None` once the queue
    /// is closed and empty.
    pub fn pop(&self) -> Option<T> {
        let mut s = self.lock();
        loop {
            if let Some(client) = s.turn.pop_front() {
                let q = s
                    .waiting
                    .get_mut(&client)
                    .expect("a client in turn has requests");
                let item = q.pop_front().expect("non-empty");
                if q.is_empty() {
                    s.waiting.remove(&client);
                } else {
                    s.turn.push_back(client);
                }
                s.len -= 1;
                return Some(item);
            }
            if s.closed {
                return None;
            }
            s = self.ready.wait(s).unwrap_or_else(|p| p.into_inner());
        }
    }

    /// Refuses new requests; [`FairQueue::pop`] still hands out the waiting ones.
    pub fn close(&self) {
        self.lock().closed = true;
        self.ready.notify_all();
    }

    /// Requests waiting now.
    pub fn len(&self) -> usize {
        self.lock().len
    }

    /// Whether no request waits.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

impl<T> FairQueue<T> {
    /// The next waiting request of any client but `client`, round-robin, without waiting
    /// (a worker running a long batch of `client` serves one between two of its slices).
    pub fn pop_other(&self, client: &ClientId) -> Option<T> {
        let mut s = self.lock();
        let at = s.turn.iter().position(|c| c != client)?;
        let other = s.turn.remove(at).expect("in range");
        let q = s
            .waiting
            .get_mut(&other)
            .expect("a client in turn has requests");
        let item = q.pop_front().expect("non-empty");
        if q.is_empty() {
            s.waiting.remove(&other);
        } else {
            s.turn.push_back(other);
        }
        s.len -= 1;
        Some(item)
    }
}

/// A batch longer than this runs in slices of this many ops; between two slices the
/// worker may serve one waiting request of another client ([`with_between_slices`]).
pub const BATCH_SLICE: usize = 64;

thread_local! {
    static BETWEEN_SLICES: std::cell::RefCell<Option<std::rc::Rc<dyn Fn()>>> =
        const { std::cell::RefCell::new(None) };
}

/// Runs `f` with `hook` called between two slices of every batch that `f` runs on this
/// thread (the transport's heavy workers: `hook` serves one request of another client).
/// A request that the hook runs gets no hook of its own (no nesting).
pub fn with_between_slices<R>(hook: std::rc::Rc<dyn Fn()>, f: impl FnOnce() -> R) -> R {
    let old = BETWEEN_SLICES.with(|h| h.replace(Some(hook)));
    struct Restore(Option<std::rc::Rc<dyn Fn()>>);
    impl Drop for Restore {
        fn drop(&mut self) {
            let old = self.0.take();
            BETWEEN_SLICES.with(|h| *h.borrow_mut() = old);
        }
    }
    let _restore = Restore(old);
    f()
}

/// Called by a batch between two of its slices: runs this thread's hook, if any, with the
/// hook removed meanwhile (so the request it serves does not serve others in turn).
pub(crate) fn between_slices() {
    let hook = BETWEEN_SLICES.with(|h| h.borrow_mut().take());
    if let Some(h) = hook {
        struct Restore(Option<std::rc::Rc<dyn Fn()>>);
        impl Drop for Restore {
            fn drop(&mut self) {
                let h = self.0.take();
                BETWEEN_SLICES.with(|slot| *slot.borrow_mut() = h);
            }
        }
        let r = Restore(Some(h.clone()));
        h();
        drop(r);
    }
}
