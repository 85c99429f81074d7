//! Replies: error replies and the mapping of the episode's errors to error kinds, the
//! step reply and the task of a new episode, and the bounds on the encoded size of each
//! kind of batch result (so a reply is refused before the work is done).

use excavator_baselines::LoopStep;
use excavator_env::task::{Episode, TaskError, OBS_DIM, SURFACE_AHEAD_DIM};
use excavator_env::CommandError;
use excavator_protocol::{
    bounded_text, encoded_len, ActionMode, BatchOp, BatchResult, ErrorKind, ErrorReply, ResetReply,
    ResponseBody, SessionInfo, StepReply, TaskInfo, HEADER_BYTES, MAX_TEXT_BYTES,
};

/// An error reply, its message bounded to [`MAX_TEXT_BYTES`].
pub(crate) fn error_reply(kind: ErrorKind, message: impl Into<String>) -> ErrorReply {
    ErrorReply {
        kind,
        message: bounded_text(message.into()),
        expected_seq: None,
    }
}

/// A whole encoded response of an error to the request with `id` (the transport's
/// refusals and its answer to a handler that panicked).
pub(crate) fn error_response_bytes(
    id: u64,
    kind: ErrorKind,
    message: impl Into<String>,
) -> Vec<u8> {
    excavator_protocol::encode(&excavator_protocol::Response {
        version: excavator_protocol::PROTOCOL_VERSION,
        id,
        body: err(kind, message),
    })
}

/// An error reply as a response body.
pub(crate) fn err(kind: ErrorKind, message: impl Into<String>) -> ResponseBody {
    ResponseBody::Error(error_reply(kind, message))
}

/// The reply to a request that names no live session.
pub(crate) fn unknown_session() -> ErrorReply {
    error_reply(
        ErrorKind::UnknownSession,
        "unknown session (never created, closed or reclaimed)",
    )
}

/// The error kind of an episode's error.
pub(crate) fn task_error(e: TaskError) -> ErrorReply {
    match e {
        TaskError::ActionLength { .. } => error_reply(ErrorKind::WrongActionLength, e.to_string()),
        TaskError::Action(CommandError::NonFinite { .. }) => {
            error_reply(ErrorKind::NonFiniteAction, e.to_string())
        }
        TaskError::Action(CommandError::OutOfRange { .. }) => {
            error_reply(ErrorKind::ActionOutOfRange, e.to_string())
        }
        TaskError::EpisodeOver => error_reply(ErrorKind::EpisodeOver, e.to_string()),
        // Met inside a step: the episode is over, and the message says which stage.
        TaskError::NonFinite(_) => error_reply(ErrorKind::EpisodeOver, e.to_string()),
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

/// The reply to a step of the closed loop: the one mapping from an episode's step
/// ([`excavator_env::task::StepResult`] and its `StepInfo`, with the command applied) to
/// the fields `excavator_protocol::STEP_REPLY_FIELDS` declares. Every step reply the server
/// sends, a plain step's and a batch op's, and every cached one, is built here.
pub(crate) fn step_reply(s: LoopStep) -> StepReply {
    let r = s.result;
    // Free space: no soil figures (zeros).
    let soil = r.info.soil.unwrap_or_default();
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
        soil_tangential_force_n: soil.tangential_force_n,
        soil_normal_force_n: soil.normal_force_n,
        soil_penetration_m: soil.penetration_m,
        soil_cut_m3: soil.cut_m3,
        soil_carried_m3: soil.carried_m3,
        soil_pile_m3: soil.pile_m3,
        soil_spilt_m3: soil.spilt_m3,
        base_pitch_deg: r.info.base_pitch_deg,
        surface_ahead: r.surface_ahead.map_or_else(Vec::new, |s| s.to_vec()),
    }
}

/// The task of the episode `e`, which has just started.
pub(crate) fn task_info(e: &Episode) -> TaskInfo {
    let r = e.reference();
    let sc = e.scenario();
    let len = sc.line.length_m;
    TaskInfo {
        scenario: sc.name.clone(),
        contact: !matches!(sc.contact, excavator_env::task::Contact::FreeSpace {}),
        line_start_m: r.start.to_vec(),
        line_end_m: vec![
            r.start[0] + len * r.direction[0],
            r.start[1] + len * r.direction[1],
        ],
        pins_m: current_pins(e),
        duration_s: (r.points.len() - 1) as f64 * r.dt,
    }
}

/// The reply to a new episode: its first observation and its task.
pub(crate) fn reset_reply(e: &Episode, obs: &excavator_env::task::Observation) -> ResetReply {
    ResetReply {
        obs: obs.to_vec(),
        task: task_info(e),
        surface_ahead: e.surface_ahead().map_or_else(Vec::new, |s| s.to_vec()),
    }
}

/// Upper bounds of the encoded size of one result of each kind, bytes: a result with
/// every text at its longest (names at the admission bound, messages at
/// [`MAX_TEXT_BYTES`]).
pub(crate) struct ReplyBounds {
    step_result_bytes: usize,
    reset_result_bytes: usize,
    error_result_bytes: usize,
    session_info_bytes: usize,
}

impl ReplyBounds {
    /// The bounds for scenario names of at most `max_name_bytes` bytes.
    pub(crate) fn new(max_name_bytes: usize) -> Self {
        let name = "n".repeat(max_name_bytes);
        let text = "t".repeat(MAX_TEXT_BYTES);
        let task = TaskInfo {
            scenario: name.clone(),
            contact: false,
            line_start_m: vec![0.0; 2],
            line_end_m: vec![0.0; 2],
            pins_m: vec![0.0; 6],
            duration_s: 0.0,
        };
        // Every vector and text at its most (the declaration's lengths).
        let step = StepReply::longest(OBS_DIM, SURFACE_AHEAD_DIM);
        Self {
            step_result_bytes: encoded_len(&BatchResult::Step(step)),
            reset_result_bytes: encoded_len(&BatchResult::Reset(ResetReply {
                obs: vec![0.0; OBS_DIM],
                task,
                surface_ahead: vec![0.0; SURFACE_AHEAD_DIM],
            })),
            error_result_bytes: encoded_len(&BatchResult::Err(ErrorReply {
                kind: ErrorKind::Internal,
                message: text,
                expected_seq: Some(u64::MAX),
            })),
            session_info_bytes: encoded_len(&SessionInfo {
                session: [0; 16],
                scenario: name,
                mode: ActionMode::Direct,
                steps: 0,
                seq: 0,
                idle_s: 0.0,
            }),
        }
    }

    /// The largest reply a batch of `ops` can get, bytes.
    pub(crate) fn batch(&self, ops: &[BatchOp]) -> usize {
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

    /// The largest reply a list of `sessions` sessions can get, bytes.
    pub(crate) fn list(&self, sessions: usize) -> usize {
        HEADER_BYTES + 4 + 8 + sessions * self.session_info_bytes
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use excavator_baselines::{ClosedLoop, Residual};
    use excavator_env::task::Scenario;

    /// The mapping fills every field at a length the declaration admits, in free space
    /// and in soil, with the surface observation off and on, and within the bound of a
    /// batch's step result.
    #[test]
    fn a_step_reply_has_the_declared_lengths() {
        let bounds = ReplyBounds::new(128);
        for (preset, surface) in [("free-0", false), ("gravel-p30", false), ("gravel-0", true)] {
            let mut sc = Scenario::preset(preset).unwrap();
            sc.observation.surface_ahead = surface;
            let (episode, _) = Episode::new(sc, 3).unwrap();
            let mut lp = ClosedLoop::with_episode(episode, None, Residual::default());
            for k in 0..20 {
                let r = step_reply(lp.step(&[0.3, -0.2, 0.1]).unwrap());
                assert_eq!(
                    r.misfit(OBS_DIM, SURFACE_AHEAD_DIM),
                    None,
                    "{preset} step {k}"
                );
                assert_eq!(r.surface_ahead.is_empty(), !surface, "{preset}");
                assert!(encoded_len(&BatchResult::Step(r)) <= bounds.step_result_bytes);
            }
        }
    }
}
