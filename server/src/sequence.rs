//! The `SequenceMismatch` reply: the session's sequence number in its structured field
//! (`ErrorReply::expected_seq`) and a message that never names a sequence number that does
//! not exist (a fresh session has no last applied request).

use excavator_protocol::{bounded_text, ErrorKind, ErrorReply};

/// A `SequenceMismatch` for request `seq` on a session at `session_seq`. `repeats`: the
/// kind of the session's last applied request (`step` or `reset`) and that of this one,
/// when the request repeats that last one's number with the other kind.
pub(crate) fn sequence_mismatch(
    seq: u64,
    session_seq: u64,
    repeats: Option<(&str, &str)>,
) -> ErrorReply {
    let message = match (repeats, session_seq) {
        (Some((last, this)), _) => format!(
            "request seq {seq} repeats a {last}, not a {this} (the session is at seq {session_seq})"
        ),
        (None, 0) => format!(
            "request seq {seq}, but the session is at seq 0 (nothing applied yet: send seq 0)"
        ),
        (None, n) => format!(
            "request seq {seq}, but the session is at seq {n} (a retry may repeat only the last applied request, seq {})",
            n - 1
        ),
    };
    ErrorReply {
        kind: ErrorKind::SequenceMismatch,
        message: bounded_text(message),
        expected_seq: Some(session_seq),
    }
}
