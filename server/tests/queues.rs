//! The queue a request goes to (`transport::is_heavy`), read from its bytes without
//! decoding: create, reset, batches of more than `LIGHT_BATCH_OPS` ops and anything above
//! `LIGHT_MAX_BYTES` are heavy; the rest, and bytes that are not a request, are light (the
//! worker answers those with a typed error).

use excavator_protocol::*;
use excavator_server::transport::{is_heavy, LIGHT_BATCH_OPS, LIGHT_MAX_BYTES};

fn bytes(body: RequestBody) -> Vec<u8> {
    encode(&Request {
        version: PROTOCOL_VERSION,
        id: 1,
        body,
    })
}

fn steps(n: u64) -> RequestBody {
    RequestBody::Batch {
        ops: (0..n)
            .map(|_| BatchOp::Step {
                session: [1; 16],
                seq: 0,
                action: vec![0.0; 3],
            })
            .collect(),
    }
}

#[test]
fn heavy_requests_are_told_from_their_bytes() {
    let s = [3; 16];
    let cases = [
        (RequestBody::Spec, false),
        (
            RequestBody::CreateSession {
                scenario_json: String::new(),
                mode: ActionMode::Direct,
                seed: 0,
            },
            true,
        ),
        (
            RequestBody::Reset {
                session: s,
                seq: 0,
                seed: None,
                scenario_json: None,
            },
            true,
        ),
        (
            RequestBody::Step {
                session: s,
                seq: 0,
                action: vec![0.0; 3],
            },
            false,
        ),
        (RequestBody::Close { session: s }, false),
        (RequestBody::ListSessions, false),
        (steps(LIGHT_BATCH_OPS), false),
        (steps(LIGHT_BATCH_OPS + 1), true),
    ];
    for (body, heavy) in cases {
        let what = format!("{:?}", RequestKind::of(&body));
        assert_eq!(is_heavy(&bytes(body)), heavy, "{what}");
    }
    // Size alone: a spec request padded past the light bound (not a valid request; the
    // worker refuses it) is heavy.
    let mut big = bytes(RequestBody::Spec);
    big.resize(LIGHT_MAX_BYTES + 1, 0);
    assert!(is_heavy(&big));
    // A batch whose op count is cut off is heavy (it may be long); a message without a
    // variant index, or with an unknown one, is light.
    let b = bytes(steps(1));
    assert!(is_heavy(&b[..HEADER_BYTES + 4 + 3]));
    assert!(!is_heavy(&b[..HEADER_BYTES + 3]));
    let mut unknown = bytes(RequestBody::Spec);
    unknown[HEADER_BYTES..HEADER_BYTES + 4].copy_from_slice(&99u32.to_le_bytes());
    assert!(!is_heavy(&unknown));
}
