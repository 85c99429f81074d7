//! Sessions and the request handlers.
//!
//! Concurrency: the session table is a map from id to an entry behind its own lock. The
//! table is locked only to find, insert or remove an entry; a request then works on its
//! session under that session's lock alone, so requests for different sessions run in
//! parallel and a long request delays only its own session. Every handler runs under
//! `catch_unwind`: a panic becomes an [`ErrorKind::Internal`] reply, and the sessions whose
//! lock it poisoned are closed (their state may be half-updated).
//!
//! Admission control: every cost a scenario can ask for is bounded on arrival, before it
//! is spent (see [`Admission`] and `README.md`, "excavator serve").

use excavator_baselines::{make, BaselineConfig, ClosedLoop, LoopStep, Residual};
use excavator_env::task::{Episode, Scenario, TaskError, OBSERVATION_LAYOUT, OBS_DIM};
use excavator_env::CommandError;
use excavator_protocol::*;
use rand::rngs::StdRng;
use rand::{RngCore, SeedableRng};
use std::collections::HashMap;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

/// Batches of at least this many distinct sessions are stepped on all cores.
const PARALLEL_BATCH: usize = 32;

/// The control period of every served session, s. Fixed, so that the spec's `dt` holds
/// for every session and a scenario cannot buy a cost per simulated second (1 ns: 10^7
/// control steps per second of episode) or per step (10,000 s: one step of millions of
/// substeps) that the other bounds would have to catch.
pub const CONTROL_PERIOD_S: f64 = 0.01;

/// Bounds on what one scenario may cost, checked when a session is created or reset,
/// before the episode is built.
#[derive(Debug, Clone, PartialEq)]
pub struct AdmissionLimits {
    /// Longest `scenario_json`, bytes. Default 65,536 (a full scenario with every plant
    /// parameter written out is about 6 KB).
    pub max_scenario_bytes: usize,
    /// Longest scenario name, bytes (it is stored and echoed in every reset reply and
    /// session list). Default 128.
    pub max_name_bytes: usize,
    /// Longest episode, line duration plus settle time, s. Default 30 (the paper's lines
    /// take 8 s plus 1 s settle). This bounds the steps of an episode (3,000 at 10 ms)
    /// and so a session's memory: the reference holds one 184-byte point per step and
    /// the metrics one `f64` per step.
    pub max_episode_s: f64,
    /// Most plant substeps per control period, whether the plant chose them from its
    /// stiffest mode (`Plant::worst_case_substeps`) or the scenario set
    /// `plant.integrator.substeps`. Default 200 (the default plant's ceiling is 43; it takes
    /// ~7 on average): bounds the cost of a step at about 5x the default's ceiling. It is what bounds stiffness (bulk
    /// modulus, soil and end-stop stiffness, ...) without naming each parameter.
    pub max_substeps: u32,
}

impl Default for AdmissionLimits {
    fn default() -> Self {
        Self {
            max_scenario_bytes: 64 << 10,
            max_name_bytes: 128,
            max_episode_s: 30.0,
            max_substeps: 200,
        }
    }
}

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

/// The last applied step or reset of a session, kept to answer a retry.
#[derive(Clone)]
enum Cached {
    Step(StepReply),
    Reset(ResetReply),
}

struct Session {
    /// The episode, with TDCSA-ISS in residual mode (the loop `excavator eval` runs).
    lp: ClosedLoop,
    next_seed: u64,
    /// Steps and resets applied since the session was created.
    seq: u64,
    /// The reply of the request with sequence number `seq - 1`.
    last: Option<Cached>,
}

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
struct Entry {
    session: Mutex<Session>,
    summary: Mutex<Summary>,
    /// Server clock of the last request that named the session, s (`f64` bits).
    last_used: AtomicU64,
}

impl Entry {
    fn touch(&self, now_s: f64) {
        self.last_used.store(now_s.to_bits(), Ordering::Relaxed);
    }

    fn last_used_s(&self) -> f64 {
        f64::from_bits(self.last_used.load(Ordering::Relaxed))
    }

    fn lock(&self) -> MutexGuard<'_, Session> {
        // A poisoned session is removed from the table by the request that poisoned it;
        // one still reached through a clone of its entry is unusable.
        self.session.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn summarise(&self, s: &Session) {
        let mut m = self.summary.lock().unwrap_or_else(|p| p.into_inner());
        m.steps = s.lp.episode().steps() as u64;
        m.seq = s.seq;
        if m.scenario != s.lp.episode().scenario().name {
            m.scenario = s.lp.episode().scenario().name.clone();
        }
    }
}

type Table = HashMap<SessionId, Arc<Entry>>;

/// The server's sessions. All methods take `&self`: one `Sessions` is shared by the worker
/// threads.
pub struct Sessions {
    server_id: String,
    limits: Limits,
    baseline: BaselineConfig,
    table: Mutex<Table>,
    /// A lower bound on the oldest `last_used` of the table (f64 bits), so `reclaim` scans
    /// only when something may have expired.
    oldest_use: AtomicU64,
    ids: Mutex<StdRng>,
    /// Upper bounds of the encoded size of one batch result of each kind, bytes.
    step_result_bytes: usize,
    reset_result_bytes: usize,
    error_result_bytes: usize,
    session_info_bytes: usize,
    /// Test hook: a create or reset with this seed panics inside its handler.
    panic_seed: Option<u64>,
}

fn err(kind: ErrorKind, message: impl Into<String>) -> ResponseBody {
    ResponseBody::Error(error_reply(kind, message))
}

fn error_reply(kind: ErrorKind, message: impl Into<String>) -> ErrorReply {
    ErrorReply {
        kind,
        message: bounded_text(message.into()),
    }
}

fn unknown_session() -> ErrorReply {
    error_reply(
        ErrorKind::UnknownSession,
        "unknown session (never created, closed or reclaimed)",
    )
}

fn lock_table(t: &Mutex<Table>) -> MutexGuard<'_, Table> {
    // The table is only read and written by HashMap operations, which leave it whole even
    // if a thread panics while holding the lock: a poisoned lock is still a usable table.
    t.lock().unwrap_or_else(|p| p.into_inner())
}

/// Parses `scenario_json`: empty = default, a preset name, or a JSON object of `Scenario`
/// fields. An object is merged field by field (recursively) over the default scenario, or
/// over the preset named by its `"preset"` key, so `{"preset": "gravel-0", "payload_kg":
/// 500, "line": {"incline_deg": 10}}` changes just those fields. An object whose `mode` tag
/// differs from the base's (the contact mode) replaces it instead of merging.
pub fn parse_scenario(text: &str) -> Result<Scenario, ErrorReply> {
    let t = text.trim();
    if t.is_empty() {
        return Ok(Scenario::default());
    }
    if !t.starts_with('{') {
        return Scenario::preset(t)
            .map_err(|e| error_reply(ErrorKind::InvalidScenario, e.to_string()));
    }
    let bad = |m: String| error_reply(ErrorKind::InvalidScenario, m);
    let mut over: serde_json::Value =
        serde_json::from_str(t).map_err(|e| bad(format!("scenario JSON: {e}")))?;
    let base = match over.as_object_mut().and_then(|o| o.remove("preset")) {
        None => Scenario::default(),
        Some(serde_json::Value::String(name)) => {
            Scenario::preset(&name).map_err(|e| bad(e.to_string()))?
        }
        Some(other) => {
            return Err(bad(format!(
                "scenario JSON: `preset` must be a preset name, got {other}"
            )))
        }
    };
    let mut merged = serde_json::to_value(&base).map_err(|e| bad(format!("scenario JSON: {e}")))?;
    merge(&mut merged, over);
    serde_json::from_value(merged).map_err(|e| bad(format!("scenario JSON: {e}")))
}

fn merge(base: &mut serde_json::Value, over: serde_json::Value) {
    use serde_json::Value;
    match (base, over) {
        (Value::Object(b), Value::Object(o)) => {
            let retag = matches!((b.get("mode"), o.get("mode")), (Some(x), Some(y)) if x != y);
            if retag {
                *b = o;
                return;
            }
            for (k, v) in o {
                match b.get_mut(&k) {
                    Some(slot) => merge(slot, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (slot, v) => *slot = v,
    }
}

fn task_error(e: TaskError) -> ErrorReply {
    match e {
        TaskError::ActionLength { .. } => error_reply(ErrorKind::WrongActionLength, e.to_string()),
        TaskError::Action(CommandError::NonFinite { .. }) => {
            error_reply(ErrorKind::NonFiniteAction, e.to_string())
        }
        TaskError::Action(CommandError::OutOfRange { .. }) => {
            error_reply(ErrorKind::ActionOutOfRange, e.to_string())
        }
        TaskError::EpisodeOver => error_reply(ErrorKind::EpisodeOver, e.to_string()),
        other => error_reply(ErrorKind::InvalidScenario, other.to_string()),
    }
}

fn flat(pins: excavator_env::mechanics::Pins) -> Vec<f64> {
    vec![
        pins.arm_pin[0],
        pins.arm_pin[1],
        pins.bucket_pin[0],
        pins.bucket_pin[1],
        pins.tip[0],
        pins.tip[1],
    ]
}

fn current_pins(e: &Episode) -> Vec<f64> {
    flat(e.plant().front().pins(&e.plant().state().mech.q))
}

fn step_reply(s: LoopStep) -> StepReply {
    let r = s.result;
    StepReply {
        obs: r.obs.to_vec(),
        reward: r.reward,
        terminated: r.terminated,
        truncated: r.truncated,
        time_s: r.info.time_s,
        vertical_error_m: r.info.vertical_error_m,
        termination: bounded_text(r.info.termination.unwrap_or_default()),
        joint_error_rad: r.info.joint_error_rad.to_vec(),
        command: s.command.to_vec(),
        pins_m: flat(r.info.pins),
        reward_terms: r.info.reward_terms.to_vec(),
    }
}

/// The task of the episode `e` has just started.
fn task_info(e: &Episode) -> TaskInfo {
    let r = e.reference();
    let sc = e.scenario();
    let len = sc.line.length_m;
    TaskInfo {
        scenario: sc.name.clone(),
        contact: !matches!(sc.contact, excavator_env::task::Contact::FreeSpace),
        line_start_m: r.start.to_vec(),
        line_end_m: vec![
            r.start[0] + len * r.direction[0],
            r.start[1] + len * r.direction[1],
        ],
        pins_m: current_pins(e),
        duration_s: (r.points.len() - 1) as f64 * r.dt,
    }
}

impl AdmissionLimits {
    /// Checks what can be checked from the text alone: its size.
    fn check_text(&self, text: &str) -> Result<(), ErrorReply> {
        if text.len() > self.max_scenario_bytes {
            return Err(error_reply(
                ErrorKind::LimitExceeded,
                format!(
                    "scenario of {} bytes exceeds the {}-byte limit",
                    text.len(),
                    self.max_scenario_bytes
                ),
            ));
        }
        Ok(())
    }

    /// Checks a parsed scenario's declared costs before its episode is built.
    fn check_scenario(&self, sc: &Scenario) -> Result<(), ErrorReply> {
        if sc.name.len() > self.max_name_bytes {
            return Err(error_reply(
                ErrorKind::LimitExceeded,
                format!(
                    "scenario name of {} bytes exceeds the {}-byte limit",
                    sc.name.len(),
                    self.max_name_bytes
                ),
            ));
        }
        let dt = sc.plant.integrator.control_period_s;
        if dt != CONTROL_PERIOD_S {
            return Err(error_reply(ErrorKind::InvalidScenario, format!("plant.integrator.control_period_s = {dt} s: served sessions run at the fixed {CONTROL_PERIOD_S} s control period")));
        }
        let len = sc.line.duration_s + sc.settle_s;
        if !(len.is_finite() && len <= self.max_episode_s) {
            return Err(error_reply(
                ErrorKind::LimitExceeded,
                format!(
                    "episode of {len} s (line.duration_s {} + settle_s {}) exceeds the {} s limit",
                    sc.line.duration_s, sc.settle_s, self.max_episode_s
                ),
            ));
        }
        if sc.plant.integrator.substeps > self.max_substeps {
            return Err(error_reply(
                ErrorKind::LimitExceeded,
                format!(
                    "plant.integrator.substeps = {} exceeds the limit of {}",
                    sc.plant.integrator.substeps, self.max_substeps
                ),
            ));
        }
        Ok(())
    }

    /// Checks the built episode's plant (its substeps follow from every stiffness,
    /// randomised with the seed).
    fn check_episode(&self, e: &Episode) -> Result<(), ErrorReply> {
        let n = e.plant().substep_ceiling();
        if n > self.max_substeps {
            return Err(error_reply(
                ErrorKind::LimitExceeded,
                format!("the plant needs {n} substeps per control period for a stable integration (its stiffest mode), more than the limit of {}: lower the stiffness (e.g. hydraulics bulk modulus)", self.max_substeps),
            ));
        }
        Ok(())
    }

    /// Parses and admits `text`.
    fn scenario(&self, text: &str) -> Result<Scenario, ErrorReply> {
        self.check_text(text)?;
        let sc = parse_scenario(text)?;
        self.check_scenario(&sc)?;
        Ok(sc)
    }

    /// Builds an admitted episode.
    fn episode(
        &self,
        sc: Scenario,
        seed: u64,
    ) -> Result<(Episode, excavator_env::task::Observation), ErrorReply> {
        self.check_scenario(&sc)?;
        let (e, obs) = Episode::new(sc, seed).map_err(task_error)?;
        self.check_episode(&e)?;
        Ok((e, obs))
    }
}

impl Session {
    fn new(
        episode: Episode,
        mode: ActionMode,
        seed: u64,
        baseline: &BaselineConfig,
        residual: Residual,
    ) -> Self {
        let dt = episode.plant().control_period();
        let controller = match mode {
            ActionMode::Direct => None,
            ActionMode::Residual => {
                Some(make("tdcsa-iss", baseline, dt).expect("known controller"))
            }
        };
        Self {
            lp: ClosedLoop::with_episode(episode, controller, residual),
            next_seed: seed.wrapping_add(1),
            seq: 0,
            last: None,
        }
    }

    /// The sequence check: `Ok(None)` to apply the request, `Ok(Some(reply))` for a retry
    /// of the last applied request.
    fn sequence(&self, seq: u64) -> Result<Option<Cached>, ErrorReply> {
        if seq == self.seq {
            return Ok(None);
        }
        if seq.wrapping_add(1) == self.seq {
            if let Some(c) = &self.last {
                return Ok(Some(c.clone()));
            }
        }
        Err(error_reply(ErrorKind::SequenceMismatch, format!("request seq {seq}, but the session is at seq {} (a retry may repeat only the last applied request, seq {})", self.seq, self.seq.wrapping_sub(1))))
    }

    /// A step with its sequence number.
    fn step(&mut self, seq: u64, action: &[f64]) -> Result<StepReply, ErrorReply> {
        match self.sequence(seq)? {
            Some(Cached::Step(r)) => return Ok(r),
            Some(Cached::Reset(_)) => {
                return Err(error_reply(
                    ErrorKind::SequenceMismatch,
                    format!(
                        "request seq {seq} repeats a reset, not a step (the session is at seq {})",
                        self.seq
                    ),
                ))
            }
            None => {}
        }
        let r = self.step_episode(action)?;
        self.seq += 1;
        self.last = Some(Cached::Step(r.clone()));
        Ok(r)
    }

    /// One step of the closed loop; the action is checked before anything changes.
    fn step_episode(&mut self, action: &[f64]) -> Result<StepReply, ErrorReply> {
        self.lp.step(action).map(step_reply).map_err(task_error)
    }

    /// A reset with its sequence number; `scenario` is the request's text, parsed and
    /// admitted here (after the sequence check, so a retry is answered from the cache).
    fn reset(
        &mut self,
        seq: u64,
        seed: Option<u64>,
        scenario: Option<&str>,
        limits: &AdmissionLimits,
        panic_seed: Option<u64>,
    ) -> Result<ResetReply, ErrorReply> {
        match self.sequence(seq)? {
            Some(Cached::Reset(r)) => return Ok(r),
            Some(Cached::Step(_)) => {
                return Err(error_reply(
                    ErrorKind::SequenceMismatch,
                    format!(
                        "request seq {seq} repeats a step, not a reset (the session is at seq {})",
                        self.seq
                    ),
                ))
            }
            None => {}
        }
        let sc = match scenario {
            Some(t) => limits.scenario(t)?,
            None => self.lp.episode().scenario().clone(),
        };
        let seed = seed.unwrap_or(self.next_seed);
        if panic_seed == Some(seed) {
            panic!("injected fault (test hook) in reset with seed {seed}");
        }
        let (episode, obs) = limits.episode(sc, seed)?;
        self.lp.set_episode(episode);
        self.next_seed = seed.wrapping_add(1);
        let r = ResetReply {
            obs: obs.to_vec(),
            task: task_info(self.lp.episode()),
        };
        self.seq += 1;
        self.last = Some(Cached::Reset(r.clone()));
        Ok(r)
    }
}

/// One op of a batch, borrowed from the request.
enum Op<'a> {
    Step {
        seq: u64,
        action: &'a [f64],
    },
    Reset {
        seq: u64,
        seed: Option<u64>,
        scenario: Option<&'a str>,
    },
}

impl Op<'_> {
    fn of(op: &BatchOp) -> (SessionId, Op<'_>) {
        match op {
            BatchOp::Step {
                session,
                seq,
                action,
            } => (*session, Op::Step { seq: *seq, action }),
            BatchOp::Reset {
                session,
                seq,
                seed,
                scenario_json,
            } => (
                *session,
                Op::Reset {
                    seq: *seq,
                    seed: *seed,
                    scenario: scenario_json.as_deref(),
                },
            ),
        }
    }
}

impl Sessions {
    /// An empty table. Session ids come from an OS-seeded CSPRNG.
    pub fn new(server_id: impl Into<String>, limits: Limits, baseline: BaselineConfig) -> Self {
        let name = "n".repeat(limits.admission.max_name_bytes);
        let text = "t".repeat(MAX_TEXT_BYTES);
        let task = TaskInfo {
            scenario: name.clone(),
            contact: false,
            line_start_m: vec![0.0; 2],
            line_end_m: vec![0.0; 2],
            pins_m: vec![0.0; 6],
            duration_s: 0.0,
        };
        let step = StepReply {
            obs: vec![0.0; OBS_DIM],
            reward: 0.0,
            terminated: false,
            truncated: false,
            time_s: 0.0,
            vertical_error_m: 0.0,
            termination: text.clone(),
            joint_error_rad: vec![0.0; 3],
            command: vec![0.0; 3],
            pins_m: vec![0.0; 6],
            reward_terms: vec![0.0; 3],
        };
        Self {
            server_id: server_id.into(),
            step_result_bytes: encoded_len(&BatchResult::Step(step)),
            reset_result_bytes: encoded_len(&BatchResult::Reset(ResetReply {
                obs: vec![0.0; OBS_DIM],
                task,
            })),
            error_result_bytes: encoded_len(&BatchResult::Err(ErrorReply {
                kind: ErrorKind::Internal,
                message: text,
            })),
            session_info_bytes: encoded_len(&SessionInfo {
                scenario: name,
                mode: ActionMode::Direct,
                steps: 0,
                seq: 0,
                idle_s: 0.0,
            }),
            limits,
            baseline,
            table: Mutex::new(HashMap::new()),
            oldest_use: AtomicU64::new(f64::INFINITY.to_bits()),
            ids: Mutex::new(StdRng::from_os_rng()),
            panic_seed: None,
        }
    }

    /// Test hook: a create or reset with episode seed `seed` panics inside its handler (to
    /// test that a panic becomes an `Internal` reply). Not reachable from the wire.
    #[doc(hidden)]
    pub fn inject_panic_on_seed(&mut self, seed: u64) {
        self.panic_seed = Some(seed);
    }

    /// The limits.
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// Number of live sessions.
    pub fn len(&self) -> usize {
        lock_table(&self.table).len()
    }

    /// Whether there are no sessions.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// A session's sequence number (tests).
    #[doc(hidden)]
    pub fn seq_of(&self, id: &SessionId) -> Option<u64> {
        let e = lock_table(&self.table).get(id).cloned()?;
        let seq = e.summary.lock().unwrap_or_else(|p| p.into_inner()).seq;
        Some(seq)
    }

    /// Whether the session table's lock is free now (tests: a long request must not hold
    /// it).
    #[doc(hidden)]
    pub fn table_is_unlocked(&self) -> bool {
        self.table.try_lock().is_ok()
    }

    /// Drops sessions idle for longer than the TTL at time `now_s`; returns how many. A
    /// session in use is not idle (its clock is set when a request finds it). Never
    /// panics, whatever other threads did to the locks.
    pub fn reclaim(&self, now_s: f64) -> usize {
        let ttl = self.limits.session_ttl_s;
        if now_s - f64::from_bits(self.oldest_use.load(Ordering::Relaxed)) <= ttl {
            return 0;
        }
        let mut t = lock_table(&self.table);
        let before = t.len();
        t.retain(|_, e| now_s - e.last_used_s() <= ttl);
        let oldest = t
            .values()
            .map(|e| e.last_used_s())
            .fold(f64::INFINITY, f64::min);
        self.oldest_use.store(oldest.to_bits(), Ordering::Relaxed);
        before - t.len()
    }

    /// Decodes, handles and encodes one request. The header (version, id) is read first:
    /// another version gets `VersionMismatch` with the request's id before the body is
    /// decoded; bytes that are not a request get `MalformedMessage` (id 0 if not even the
    /// header is readable). Exactly one reply per request, never above
    /// [`MAX_MESSAGE_BYTES`].
    pub fn handle_bytes(&self, bytes: &[u8], now_s: f64) -> Vec<u8> {
        let header = decode_header(bytes);
        let id = header.map_or(0, |(_, id)| id);
        let resp = match header {
            Some((v, id)) if v != PROTOCOL_VERSION => Response {
                version: PROTOCOL_VERSION,
                id,
                body: err(
                    ErrorKind::VersionMismatch,
                    format!("request version {v}, server version {PROTOCOL_VERSION}"),
                ),
            },
            _ => match decode_request(bytes) {
                Ok(req) => self.handle(req, now_s),
                Err(e) => Response {
                    version: PROTOCOL_VERSION,
                    id,
                    body: err(ErrorKind::MalformedMessage, e.to_string()),
                },
            },
        };
        match try_encode(&resp) {
            Ok(b) => b,
            // A backstop: replies are predicted and refused before the work is done.
            Err(e) => {
                tracing::error!(id, error = %e, "reply over the wire limit");
                encode(&Response {
                    version: PROTOCOL_VERSION,
                    id,
                    body: err(ErrorKind::ReplyTooLarge, e.to_string()),
                })
            }
        }
    }

    /// Handles one decoded request at time `now_s` (seconds on the server's clock). A
    /// handler that panics gets an `Internal` reply; the sessions it poisoned are closed.
    pub fn handle(&self, req: Request, now_s: f64) -> Response {
        let id = req.id;
        let body = if req.version != PROTOCOL_VERSION {
            err(
                ErrorKind::VersionMismatch,
                format!(
                    "request version {}, server version {PROTOCOL_VERSION}",
                    req.version
                ),
            )
        } else {
            self.reclaim(now_s);
            match catch_unwind(AssertUnwindSafe(|| self.dispatch(req.body, now_s))) {
                Ok(b) => b,
                Err(p) => {
                    let what = p
                        .downcast_ref::<&str>()
                        .map(|s| s.to_string())
                        .or_else(|| p.downcast_ref::<String>().cloned())
                        .unwrap_or_default();
                    let closed = {
                        let mut t = lock_table(&self.table);
                        let before = t.len();
                        t.retain(|_, e| !e.session.is_poisoned());
                        before - t.len()
                    };
                    tracing::error!(id, panic = %what, closed, "handler panicked");
                    err(ErrorKind::Internal, format!("internal error while handling the request (reported in the server log); {closed} session(s) closed"))
                }
            }
        };
        match &body {
            ResponseBody::Error(e) => {
                tracing::debug!(id, kind = ?e.kind, message = %e.message, "request failed")
            }
            ResponseBody::Created { .. } => tracing::debug!(live = self.len(), "session created"),
            ResponseBody::Closed => tracing::debug!(live = self.len(), "session closed"),
            _ => {}
        }
        Response {
            version: PROTOCOL_VERSION,
            id,
            body,
        }
    }

    fn dispatch(&self, body: RequestBody, now_s: f64) -> ResponseBody {
        match body {
            RequestBody::Spec => self.on_spec(),
            RequestBody::CreateSession {
                scenario_json,
                mode,
                seed,
            } => self.on_create(&scenario_json, mode, seed, now_s),
            RequestBody::Reset {
                session,
                seq,
                seed,
                scenario_json,
            } => self.on_reset(session, seq, seed, scenario_json.as_deref(), now_s),
            RequestBody::Step {
                session,
                seq,
                action,
            } => self.on_step(session, seq, &action, now_s),
            RequestBody::Batch { ops } => self.on_batch(&ops, now_s),
            RequestBody::Close { session } => self.on_close(session),
            RequestBody::ListSessions => self.on_list(now_s),
        }
    }

    fn on_spec(&self) -> ResponseBody {
        let observation = OBSERVATION_LAYOUT
            .iter()
            .map(|(n, u, lo, hi)| Field {
                name: (*n).into(),
                unit: (*u).into(),
                low: *lo,
                high: *hi,
            })
            .collect();
        let action = ["u_boom", "u_arm", "u_bucket"]
            .iter()
            .map(|n| Field {
                name: (*n).into(),
                unit: "1 (valve command in direct mode; in residual mode see `residual`)".into(),
                low: -1.0,
                high: 1.0,
            })
            .collect();
        let a = &self.limits.admission;
        ResponseBody::Spec(Spec {
            protocol_version: PROTOCOL_VERSION,
            server_id: self.server_id.clone(),
            dt: CONTROL_PERIOD_S,
            observation,
            action,
            residual: self
                .limits
                .residual
                .layout()
                .iter()
                .map(|(n, u, lo, hi)| Field {
                    name: (*n).into(),
                    unit: (*u).into(),
                    low: *lo,
                    high: *hi,
                })
                .collect(),
            max_sessions: self.limits.max_sessions as u64,
            max_batch: self.limits.max_batch as u64,
            max_message_bytes: MAX_MESSAGE_BYTES as u64,
            session_ttl_s: self.limits.session_ttl_s,
            admission: Admission {
                max_scenario_bytes: a.max_scenario_bytes as u64,
                max_name_bytes: a.max_name_bytes as u64,
                max_episode_s: a.max_episode_s,
                max_substeps: a.max_substeps as u64,
            },
        })
    }

    fn full(&self) -> ResponseBody {
        err(
            ErrorKind::ServerFull,
            format!("server full: {} sessions", self.limits.max_sessions),
        )
    }

    fn on_create(
        &self,
        scenario_json: &str,
        mode: ActionMode,
        seed: u64,
        now_s: f64,
    ) -> ResponseBody {
        // Checked before the episode is built (cheap refusal), and again at the insert.
        if self.len() >= self.limits.max_sessions {
            return self.full();
        }
        let adm = &self.limits.admission;
        let built = adm.scenario(scenario_json).and_then(|sc| {
            if self.panic_seed == Some(seed) {
                panic!("injected fault (test hook) in create with seed {seed}");
            }
            adm.episode(sc, seed)
        });
        let (episode, obs) = match built {
            Ok(x) => x,
            Err(e) => return ResponseBody::Error(e),
        };
        let reply = ResetReply {
            obs: obs.to_vec(),
            task: task_info(&episode),
        };
        let summary = Summary {
            scenario: episode.scenario().name.clone(),
            mode,
            steps: 0,
            seq: 0,
        };
        let entry = Arc::new(Entry {
            session: Mutex::new(Session::new(
                episode,
                mode,
                seed,
                &self.baseline,
                self.limits.residual,
            )),
            summary: Mutex::new(summary),
            last_used: AtomicU64::new(now_s.to_bits()),
        });
        let mut t = lock_table(&self.table);
        if t.len() >= self.limits.max_sessions {
            return self.full();
        }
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
        t.insert(id, entry);
        self.oldest_use.fetch_min_f64(now_s);
        ResponseBody::Created {
            session: id,
            episode: reply,
        }
    }

    /// The entry of a session; its idle clock starts again (any request naming a live
    /// session counts as use, failed or not).
    fn entry(&self, id: &SessionId, now_s: f64) -> Result<Arc<Entry>, ErrorReply> {
        let e = lock_table(&self.table)
            .get(id)
            .cloned()
            .ok_or_else(unknown_session)?;
        e.touch(now_s);
        Ok(e)
    }

    fn run_op(&self, entry: &Entry, op: &Op<'_>) -> BatchResult {
        let mut s = entry.lock();
        let r = match op {
            Op::Step { seq, action } => s.step(*seq, action).map(BatchResult::Step),
            Op::Reset {
                seq,
                seed,
                scenario,
            } => s
                .reset(
                    *seq,
                    *seed,
                    *scenario,
                    &self.limits.admission,
                    self.panic_seed,
                )
                .map(BatchResult::Reset),
        };
        entry.summarise(&s);
        r.unwrap_or_else(BatchResult::Err)
    }

    fn on_reset(
        &self,
        id: SessionId,
        seq: u64,
        seed: Option<u64>,
        scenario_json: Option<&str>,
        now_s: f64,
    ) -> ResponseBody {
        match self.entry(&id, now_s).map(|e| {
            self.run_op(
                &e,
                &Op::Reset {
                    seq,
                    seed,
                    scenario: scenario_json,
                },
            )
        }) {
            Ok(BatchResult::Reset(r)) => ResponseBody::Reset(r),
            Ok(BatchResult::Err(e)) | Err(e) => ResponseBody::Error(e),
            Ok(BatchResult::Step(_)) => unreachable!("a reset op answers with a reset"),
        }
    }

    fn on_step(&self, id: SessionId, seq: u64, action: &[f64], now_s: f64) -> ResponseBody {
        match self
            .entry(&id, now_s)
            .map(|e| self.run_op(&e, &Op::Step { seq, action }))
        {
            Ok(BatchResult::Step(r)) => ResponseBody::Step(r),
            Ok(BatchResult::Err(e)) | Err(e) => ResponseBody::Error(e),
            Ok(BatchResult::Reset(_)) => unreachable!("a step op answers with a step"),
        }
    }

    /// The largest reply a batch of `ops` can get, bytes.
    fn batch_reply_bound(&self, ops: &[BatchOp]) -> usize {
        let step = self.step_result_bytes.max(self.error_result_bytes);
        let reset = self.reset_result_bytes.max(self.error_result_bytes);
        let items: usize = ops
            .iter()
            .map(|op| {
                if matches!(op, BatchOp::Step { .. }) {
                    step
                } else {
                    reset
                }
            })
            .sum();
        HEADER_BYTES + 4 + 8 + items
    }

    /// Steps and resets; each op succeeds or fails on its own. Batches of at least
    /// [`PARALLEL_BATCH`] distinct sessions run on all cores. The table is locked once, to
    /// find the sessions; each op then locks only its session.
    fn on_batch(&self, ops: &[BatchOp], now_s: f64) -> ResponseBody {
        if ops.len() > self.limits.max_batch {
            return err(
                ErrorKind::BatchTooLarge,
                format!("{} ops, limit {}", ops.len(), self.limits.max_batch),
            );
        }
        let bound = self.batch_reply_bound(ops);
        if bound > MAX_MESSAGE_BYTES {
            return err(ErrorKind::ReplyTooLarge, format!("the reply to {} ops could take {bound} bytes, more than the {MAX_MESSAGE_BYTES}-byte limit: send fewer ops", ops.len()));
        }
        let work: Vec<(Op<'_>, Option<Arc<Entry>>)> = {
            let t = lock_table(&self.table);
            ops.iter()
                .map(|op| {
                    let (id, op) = Op::of(op);
                    (op, t.get(&id).cloned())
                })
                .collect()
        };
        for (_, e) in &work {
            if let Some(e) = e {
                e.touch(now_s);
            }
        }
        let run = |(op, e): &(Op<'_>, Option<Arc<Entry>>)| match e {
            Some(e) => self.run_op(e, op),
            None => BatchResult::Err(unknown_session()),
        };
        let mut distinct: Vec<*const Entry> = work
            .iter()
            .filter_map(|(_, e)| e.as_ref().map(Arc::as_ptr))
            .collect();
        let found = distinct.len();
        distinct.sort_unstable();
        distinct.dedup();
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        if distinct.len() < found || work.len() < PARALLEL_BATCH || threads < 2 {
            // Sequential: a session named twice is used twice, in order.
            return ResponseBody::Batch(work.iter().map(run).collect());
        }
        let mut results: Vec<Option<BatchResult>> = vec![None; work.len()];
        // Small chunks handed out from a shared iterator: a thread that is preempted (by
        // zenoh's threads or a client on the same cores) does not hold up the others.
        let chunk = (work.len() / (threads * 8)).max(4);
        let chunks = Mutex::new(work.chunks(chunk).zip(results.chunks_mut(chunk)));
        let worker = || loop {
            let next = chunks.lock().unwrap_or_else(|p| p.into_inner()).next();
            match next {
                Some((w, r)) => {
                    for (item, out) in w.iter().zip(r.iter_mut()) {
                        *out = Some(run(item));
                    }
                }
                None => break,
            }
        };
        std::thread::scope(|scope| {
            for _ in 1..threads {
                scope.spawn(worker);
            }
            // The calling thread works too: one thread fewer to start and to wait for.
            worker();
        });
        ResponseBody::Batch(
            results
                .into_iter()
                .map(|r| r.expect("every op answered"))
                .collect(),
        )
    }

    fn on_close(&self, id: SessionId) -> ResponseBody {
        match lock_table(&self.table).remove(&id) {
            Some(_) => ResponseBody::Closed,
            None => ResponseBody::Error(unknown_session()),
        }
    }

    fn on_list(&self, now_s: f64) -> ResponseBody {
        let entries: Vec<Arc<Entry>> = lock_table(&self.table).values().cloned().collect();
        let bound = HEADER_BYTES + 4 + 8 + entries.len() * self.session_info_bytes;
        if bound > MAX_MESSAGE_BYTES {
            return err(ErrorKind::ReplyTooLarge, format!("a list of {} sessions could take {bound} bytes, more than the {MAX_MESSAGE_BYTES}-byte limit", entries.len()));
        }
        let mut v: Vec<SessionInfo> = entries
            .iter()
            .map(|e| {
                let m = e.summary.lock().unwrap_or_else(|p| p.into_inner()).clone();
                SessionInfo {
                    scenario: m.scenario,
                    mode: m.mode,
                    steps: m.steps,
                    seq: m.seq,
                    idle_s: now_s - e.last_used_s(),
                }
            })
            .collect();
        v.sort_by(|a, b| {
            a.scenario
                .cmp(&b.scenario)
                .then(a.idle_s.total_cmp(&b.idle_s))
        });
        ResponseBody::Sessions(v)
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
