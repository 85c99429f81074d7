//! Sessions and the request handlers.

use excavator_baselines::{make, BaselineConfig, ControlInput, Controller};
use excavator_env::task::{Episode, Scenario, StepResult, TaskError, OBSERVATION_LAYOUT};
use excavator_env::CommandError;
use excavator_protocol::*;
use rand::rngs::StdRng;
use rand::{RngCore, SeedableRng};
use std::collections::HashMap;

/// Batches of at least this many distinct sessions are stepped on all cores.
const PARALLEL_BATCH: usize = 32;

/// Server limits.
#[derive(Debug, Clone, PartialEq)]
pub struct Limits {
    /// Most sessions held at once.
    pub max_sessions: usize,
    /// Most items in one batch.
    pub max_batch: usize,
    /// Idle sessions are reclaimed after this, s. Default 300.
    pub session_ttl_s: f64,
    /// Residual actions are multiplied by this before being added to TDCSA-ISS. Default 0.2.
    pub residual_scale: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Self { max_sessions: 1024, max_batch: 1024, session_ttl_s: 300.0, residual_scale: 0.2 }
    }
}

struct Session {
    episode: Episode,
    mode: ActionMode,
    controller: Option<Box<dyn Controller>>,
    next_seed: u64,
    last_used_s: f64,
}

/// The server's sessions.
pub struct Sessions {
    server_id: String,
    limits: Limits,
    baseline: BaselineConfig,
    sessions: HashMap<SessionId, Session>,
    /// A lower bound on the oldest `last_used_s` of the table (sessions only get newer or
    /// leave), so `reclaim` scans only when something may have expired.
    oldest_use_s: f64,
    ids: StdRng,
}

fn err(kind: ErrorKind, message: impl Into<String>) -> ResponseBody {
    ResponseBody::Error(ErrorReply { kind, message: message.into() })
}

fn error_reply(kind: ErrorKind, message: impl Into<String>) -> ErrorReply {
    ErrorReply { kind, message: message.into() }
}

fn unknown_session() -> ErrorReply {
    error_reply(ErrorKind::UnknownSession, "unknown session (never created, closed or reclaimed)")
}

/// Parses `scenario_json`: empty = default, a preset name, or a JSON `Scenario`.
pub fn parse_scenario(text: &str) -> Result<Scenario, ErrorReply> {
    let t = text.trim();
    if t.is_empty() {
        return Ok(Scenario::default());
    }
    if t.starts_with('{') {
        return serde_json::from_str(t).map_err(|e| error_reply(ErrorKind::InvalidScenario, format!("scenario JSON: {e}")));
    }
    Scenario::preset(t).map_err(|e| error_reply(ErrorKind::InvalidScenario, e.to_string()))
}

fn task_error(e: TaskError) -> ErrorReply {
    match e {
        TaskError::ActionLength { .. } => error_reply(ErrorKind::WrongActionLength, e.to_string()),
        TaskError::Action(CommandError::NonFinite { .. }) => error_reply(ErrorKind::NonFiniteAction, e.to_string()),
        TaskError::Action(CommandError::OutOfRange { .. }) => error_reply(ErrorKind::ActionOutOfRange, e.to_string()),
        TaskError::EpisodeOver => error_reply(ErrorKind::EpisodeOver, e.to_string()),
        other => error_reply(ErrorKind::InvalidScenario, other.to_string()),
    }
}

fn step_reply(r: StepResult) -> StepReply {
    StepReply {
        obs: r.obs.to_vec(),
        reward: r.reward,
        terminated: r.terminated,
        truncated: r.truncated,
        time_s: r.info.time_s,
        vertical_error_m: r.info.vertical_error_m,
        termination: r.info.termination.unwrap_or_default(),
    }
}

impl Session {
    fn new(scenario: Scenario, mode: ActionMode, seed: u64, baseline: &BaselineConfig, now_s: f64) -> Result<(Self, Vec<f64>), ErrorReply> {
        let dt = scenario.plant.integrator.control_period_s;
        let (episode, obs) = Episode::new(scenario, seed).map_err(task_error)?;
        let controller = match mode {
            ActionMode::Direct => None,
            ActionMode::Residual => Some(make("tdcsa-iss", baseline, dt).expect("known controller")),
        };
        Ok((Self { episode, mode, controller, next_seed: seed.wrapping_add(1), last_used_s: now_s }, obs.to_vec()))
    }

    /// One step; the action is checked before anything changes.
    fn step(&mut self, action: &[f64], residual_scale: f64) -> Result<StepReply, ErrorReply> {
        if action.len() != 3 {
            return Err(task_error(TaskError::ActionLength { expected: 3, got: action.len() }));
        }
        let a = [action[0], action[1], action[2]];
        excavator_env::Plant::check_command(&a).map_err(|e| task_error(TaskError::Action(e)))?;
        if self.episode.ended() {
            return Err(task_error(TaskError::EpisodeOver));
        }
        let u = match &mut self.controller {
            None => a,
            Some(c) => {
                let r = *self.episode.current_reference();
                let dt = self.episode.plant().control_period();
                let input = ControlInput { t: self.episode.steps() as f64 * dt, l: self.episode.measurement().piston, l_d: r.l, ld_d: r.ld, ldd_d: r.ldd };
                let base = c.update(&input).u;
                [0, 1, 2].map(|i| (base[i] + residual_scale * a[i]).clamp(-1.0, 1.0))
            }
        };
        self.episode.step(&u).map(step_reply).map_err(task_error)
    }

    fn reset(&mut self, seed: Option<u64>, scenario: Option<Scenario>) -> Result<Vec<f64>, ErrorReply> {
        let seed = seed.unwrap_or(self.next_seed);
        let obs = self.episode.reset(seed, scenario).map_err(task_error)?;
        if let Some(c) = &mut self.controller {
            c.reset();
        }
        self.next_seed = seed.wrapping_add(1);
        Ok(obs.to_vec())
    }
}

impl Sessions {
    /// An empty table. Session ids come from an OS-seeded CSPRNG.
    pub fn new(server_id: impl Into<String>, limits: Limits, baseline: BaselineConfig) -> Self {
        Self { server_id: server_id.into(), limits, baseline, sessions: HashMap::new(), oldest_use_s: f64::INFINITY, ids: StdRng::from_os_rng() }
    }

    /// Number of live sessions.
    pub fn len(&self) -> usize {
        self.sessions.len()
    }

    /// Whether there are no sessions.
    pub fn is_empty(&self) -> bool {
        self.sessions.is_empty()
    }

    /// Drops sessions idle for longer than the TTL at time `now_s`; returns how many.
    pub fn reclaim(&mut self, now_s: f64) -> usize {
        let ttl = self.limits.session_ttl_s;
        if now_s - self.oldest_use_s <= ttl {
            return 0;
        }
        let before = self.sessions.len();
        self.sessions.retain(|_, s| now_s - s.last_used_s <= ttl);
        self.oldest_use_s = self.sessions.values().map(|s| s.last_used_s).fold(f64::INFINITY, f64::min);
        before - self.sessions.len()
    }

    /// Decodes, handles and encodes one request; malformed bytes get a
    /// `MalformedMessage` reply with id 0. Exactly one reply per request.
    pub fn handle_bytes(&mut self, bytes: &[u8], now_s: f64) -> Vec<u8> {
        let resp = match decode_request(bytes) {
            Ok(req) => self.handle(req, now_s),
            Err(e) => Response { version: PROTOCOL_VERSION, id: 0, body: err(ErrorKind::MalformedMessage, e.to_string()) },
        };
        encode(&resp)
    }

    /// Handles one decoded request at time `now_s` (seconds on the server's clock).
    pub fn handle(&mut self, req: Request, now_s: f64) -> Response {
        let body = if req.version != PROTOCOL_VERSION {
            err(ErrorKind::VersionMismatch, format!("request version {}, server version {PROTOCOL_VERSION}", req.version))
        } else {
            self.reclaim(now_s);
            match req.body {
                RequestBody::Spec => self.on_spec(),
                RequestBody::CreateSession { scenario_json, mode, seed } => self.on_create(&scenario_json, mode, seed, now_s),
                RequestBody::Reset { session, seed, scenario_json } => self.on_reset(session, seed, scenario_json, now_s),
                RequestBody::Step { session, action } => self.on_step(session, &action, now_s),
                RequestBody::StepBatch { items } => self.on_batch(&items, now_s),
                RequestBody::Close { session } => self.on_close(session),
                RequestBody::ListSessions => self.on_list(now_s),
            }
        };
        match &body {
            ResponseBody::Error(e) => tracing::debug!(id = req.id, kind = ?e.kind, message = %e.message, "request failed"),
            ResponseBody::Created { .. } => tracing::info!(live = self.sessions.len(), "session created"),
            ResponseBody::Closed => tracing::info!(live = self.sessions.len(), "session closed"),
            _ => {}
        }
        Response { version: PROTOCOL_VERSION, id: req.id, body }
    }

    fn on_spec(&self) -> ResponseBody {
        let observation = OBSERVATION_LAYOUT.iter().map(|(n, u, lo, hi)| Field { name: (*n).into(), unit: (*u).into(), low: *lo, high: *hi }).collect();
        let action = ["u_boom", "u_arm", "u_bucket"].iter().map(|n| Field { name: (*n).into(), unit: "1 (valve command, or residual in residual mode)".into(), low: -1.0, high: 1.0 }).collect();
        ResponseBody::Spec(Spec {
            protocol_version: PROTOCOL_VERSION,
            server_id: self.server_id.clone(),
            dt: Scenario::default().plant.integrator.control_period_s,
            observation,
            action,
            residual_scale: self.limits.residual_scale,
            max_sessions: self.limits.max_sessions as u64,
            max_batch: self.limits.max_batch as u64,
            max_message_bytes: MAX_MESSAGE_BYTES as u64,
            session_ttl_s: self.limits.session_ttl_s,
        })
    }

    fn on_create(&mut self, scenario_json: &str, mode: ActionMode, seed: u64, now_s: f64) -> ResponseBody {
        if self.sessions.len() >= self.limits.max_sessions {
            return err(ErrorKind::ServerFull, format!("server full: {} sessions", self.limits.max_sessions));
        }
        let scenario = match parse_scenario(scenario_json) {
            Ok(s) => s,
            Err(e) => return ResponseBody::Error(e),
        };
        match Session::new(scenario, mode, seed, &self.baseline, now_s) {
            Ok((s, obs)) => {
                let mut id = [0u8; 16];
                loop {
                    self.ids.fill_bytes(&mut id);
                    if !self.sessions.contains_key(&id) {
                        break;
                    }
                }
                self.sessions.insert(id, s);
                self.oldest_use_s = self.oldest_use_s.min(now_s);
                ResponseBody::Created { session: id, obs }
            }
            Err(e) => ResponseBody::Error(e),
        }
    }

    fn session(&mut self, id: &SessionId, now_s: f64) -> Result<&mut Session, ErrorReply> {
        let s = self.sessions.get_mut(id).ok_or_else(unknown_session)?;
        s.last_used_s = now_s;
        Ok(s)
    }

    fn on_reset(&mut self, id: SessionId, seed: Option<u64>, scenario_json: Option<String>, now_s: f64) -> ResponseBody {
        let scenario = match scenario_json.as_deref().map(parse_scenario).transpose() {
            Ok(s) => s,
            Err(e) => return ResponseBody::Error(e),
        };
        match self.session(&id, now_s).and_then(|s| s.reset(seed, scenario)) {
            Ok(obs) => ResponseBody::Reset { obs },
            Err(e) => ResponseBody::Error(e),
        }
    }

    fn on_step(&mut self, id: SessionId, action: &[f64], now_s: f64) -> ResponseBody {
        let scale = self.limits.residual_scale;
        match self.session(&id, now_s).and_then(|s| s.step(action, scale)) {
            Ok(r) => ResponseBody::Step(r),
            Err(e) => ResponseBody::Error(e),
        }
    }

    fn on_batch(&mut self, items: &[BatchItem], now_s: f64) -> ResponseBody {
        if items.len() > self.limits.max_batch {
            return err(ErrorKind::BatchTooLarge, format!("{} items, limit {}", items.len(), self.limits.max_batch));
        }
        let scale = self.limits.residual_scale;
        let mut distinct: Vec<&SessionId> = items.iter().map(|it| &it.session).collect();
        distinct.sort_unstable();
        distinct.dedup();
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        if distinct.len() < items.len() || items.len() < PARALLEL_BATCH || threads < 2 {
            // Sequential: a session listed twice steps twice, in order.
            let results = items
                .iter()
                .map(|it| match self.session(&it.session, now_s).and_then(|s| s.step(&it.action, scale)) {
                    Ok(r) => BatchResult::Ok(r),
                    Err(e) => BatchResult::Err(e),
                })
                .collect();
            return ResponseBody::Batch(results);
        }
        // Distinct sessions: take them out of the table and step them on all cores.
        let mut work: Vec<(usize, Option<Session>)> = items.iter().enumerate().map(|(k, it)| (k, self.sessions.remove(&it.session))).collect();
        let mut results: Vec<Option<BatchResult>> = vec![None; items.len()];
        let chunk = items.len().div_ceil(threads);
        std::thread::scope(|scope| {
            for (w, r) in work.chunks_mut(chunk).zip(results.chunks_mut(chunk)) {
                scope.spawn(move || {
                    for ((k, s), out) in w.iter_mut().zip(r.iter_mut()) {
                        *out = Some(match s {
                            Some(s) => {
                                s.last_used_s = now_s;
                                match s.step(&items[*k].action, scale) {
                                    Ok(r) => BatchResult::Ok(r),
                                    Err(e) => BatchResult::Err(e),
                                }
                            }
                            None => BatchResult::Err(unknown_session()),
                        });
                    }
                });
            }
        });
        for (k, s) in work {
            if let Some(s) = s {
                self.sessions.insert(items[k].session, s);
            }
        }
        ResponseBody::Batch(results.into_iter().map(|r| r.expect("every item answered")).collect())
    }

    fn on_close(&mut self, id: SessionId) -> ResponseBody {
        match self.sessions.remove(&id) {
            Some(_) => ResponseBody::Closed,
            None => ResponseBody::Error(unknown_session()),
        }
    }

    fn on_list(&self, now_s: f64) -> ResponseBody {
        let mut v: Vec<SessionInfo> = self
            .sessions
            .values()
            .map(|s| SessionInfo { scenario: s.episode.scenario().name.clone(), mode: s.mode, steps: s.episode.steps() as u64, idle_s: now_s - s.last_used_s })
            .collect();
        v.sort_by(|a, b| a.scenario.cmp(&b.scenario).then(a.idle_s.total_cmp(&b.idle_s)));
        ResponseBody::Sessions(v)
    }
}
