//! Admission control, exactly-once steps, panics, bounded replies, concurrency and a
//! seeded fuzz test of the request handlers (in-process; the zenoh side is in the root
//! package's `tests/serve.rs`).

use excavator_baselines::BaselineConfig;
use excavator_env::task::{Episode, Scenario};
use excavator_protocol::*;
use excavator_server::{Limits, Sessions};
use rand::{Rng, SeedableRng};
use std::sync::Arc;
use std::time::Instant;

use crate::common::hostile::hostile_scenarios;

fn server(limits: Limits) -> Sessions {
    Sessions::new("hard", limits, BaselineConfig::default())
}

fn create(s: &Sessions, scenario: &str, seed: u64) -> SessionId {
    match s
        .handle(
            Request::new(
                1,
                RequestBody::CreateSession {
                    scenario_json: scenario.into(),
                    mode: ActionMode::Direct,
                    seed,
                },
            ),
            0.0,
        )
        .body
    {
        ResponseBody::Created { session, .. } => session,
        other => panic!("create failed: {other:?}"),
    }
}

fn error(r: &Response) -> &ErrorReply {
    match &r.body {
        ResponseBody::Error(e) => e,
        other => panic!("expected an error, got {other:?}"),
    }
}

/// The hostile scenarios: each is refused with a typed error, before its
/// episode is built (a test hook counts the episodes about to be built), except the one
/// whose substeps follow from a stiffness, which only the built plant knows; and the
/// server goes on.
#[test]
fn hostile_scenarios_get_typed_errors_on_arrival() {
    use std::sync::atomic::{AtomicUsize, Ordering};
    let built = Arc::new(AtomicUsize::new(0));
    let mut s = server(Limits::default());
    {
        let built = built.clone();
        s.inject_seed_hook(move |_| {
            built.fetch_add(1, Ordering::SeqCst);
        });
    }
    let good = create(&s, "free-0", 0);
    let cases = hostile_scenarios();
    for (what, json, want) in cases {
        let before = built.load(Ordering::SeqCst);
        let r = s.handle(
            Request::new(
                2,
                RequestBody::CreateSession {
                    scenario_json: json.clone(),
                    mode: ActionMode::Residual,
                    seed: 0,
                },
            ),
            0.0,
        );
        let e = error(&r);
        assert_eq!(e.kind, want, "{what}: {}", e.message);
        assert!(e.message.len() <= MAX_TEXT_BYTES, "{what}: message bounded");
        // The same in a reset of a live session, which stays as it was.
        let r = s.handle(
            Request::new(
                3,
                RequestBody::Reset {
                    session: good,
                    seq: 0,
                    seed: None,
                    scenario_json: Some(json),
                },
            ),
            0.0,
        );
        assert_eq!(error(&r).kind, want, "{what} (reset)");
        let episodes = built.load(Ordering::SeqCst) - before;
        let from_the_plant = what == "bulk modulus 1e15";
        assert_eq!(
            episodes,
            if from_the_plant { 2 } else { 0 },
            "{what}: episodes built for the create and the reset"
        );
    }
    assert_eq!(s.len(), 1);
    assert_eq!(
        s.seq_of(&good),
        Some(0),
        "the refused resets changed nothing"
    );
    // At the bounds, sessions are admitted: a 30 s episode and a 128-byte name.
    let at = format!(
        r#"{{"name": "{}", "line": {{"duration_s": 29}}, "settle_s": 1}}"#,
        "n".repeat(128)
    );
    let id = create(&s, &at, 0);
    let r = s.handle(
        Request::new(
            4,
            RequestBody::Step {
                session: id,
                seq: 0,
                action: vec![0.0; 3],
            },
        ),
        0.0,
    );
    assert!(matches!(r.body, ResponseBody::Step(_)), "{r:?}");
    // The plant's own substeps for a stiffer but bounded oil (4x the default bulk modulus:
    // twice the hydraulic-spring frequency) are admitted.
    let stiff = create(
        &s,
        r#"{"plant": {"hydraulics": {"bulk_modulus_pa": 4.8e9}}}"#,
        0,
    );
    assert!(matches!(
        s.handle(
            Request::new(
                5,
                RequestBody::Step {
                    session: stiff,
                    seq: 0,
                    action: vec![0.0; 3]
                }
            ),
            0.0
        )
        .body,
        ResponseBody::Step(_)
    ));
}

/// The longest admitted episode's session memory: the reference's points and the
/// metrics' per-step buffer are bounded by the episode length.
#[test]
fn the_longest_admitted_episode_has_a_bounded_reference() {
    let limits = Limits::default();
    let mut sc = Scenario::default();
    sc.line.duration_s = limits.admission.max_episode_s - sc.settle_s;
    let (e, _) = Episode::new(sc, 0).unwrap();
    let steps = (limits.admission.max_episode_s / 0.01).round() as usize;
    assert_eq!(e.reference().points.len(), steps + 1);
    let bytes = e.reference().points.capacity() * std::mem::size_of_val(&e.reference().points[0]);
    // 3,001 points of 184 bytes: 0.55 MB, the bound docs/serve.md documents per session.
    assert!(
        bytes <= 600_000,
        "reference of the longest episode: {bytes} bytes"
    );
}

/// A step whose reply is lost and that is sent again with the same sequence number is
/// applied once: the retry gets the cached reply, bit for bit, and the episode continues
/// exactly as an in-process episode stepped once per action.
#[test]
fn a_retried_step_is_applied_once() {
    let s = server(Limits::default());
    let id = create(&s, "gravel-0", 4);
    let (mut local, _) = Episode::new(Scenario::preset("gravel-0").unwrap(), 4).unwrap();
    for k in 0..40u64 {
        let a = vec![0.3 * (k as f64 * 0.1).sin(), 0.4, -0.2];
        let first = s.handle(
            Request::new(
                10 + k,
                RequestBody::Step {
                    session: id,
                    seq: k,
                    action: a.clone(),
                },
            ),
            0.0,
        );
        // The reply is "lost": the client sends the same request again with a new id.
        let retry = s.handle(
            Request::new(
                1000 + k,
                RequestBody::Step {
                    session: id,
                    seq: k,
                    action: a.clone(),
                },
            ),
            0.0,
        );
        assert_eq!(retry.id, 1000 + k);
        assert_eq!(
            first.body, retry.body,
            "step {k}: the retry gets the cached reply"
        );
        let l = local.step(&a).unwrap();
        match first.body {
            ResponseBody::Step(r) => assert_eq!(r.obs, l.obs.to_vec(), "step {k}: applied once"),
            other => panic!("{other:?}"),
        }
    }
    assert_eq!(s.seq_of(&id), Some(40));
    // Anything but the session's number or the last one is refused, saying where it is.
    for bad in [0u64, 38, 41, u64::MAX] {
        let e = error(&s.handle(
            Request::new(
                5,
                RequestBody::Step {
                    session: id,
                    seq: bad,
                    action: vec![0.0; 3],
                },
            ),
            0.0,
        ))
        .clone();
        assert_eq!(e.kind, ErrorKind::SequenceMismatch, "seq {bad}");
        assert!(e.message.contains("at seq 40"), "{}", e.message);
    }
    // A reset is exactly-once too; a retry of it as a step is a mismatch.
    let r1 = s.handle(
        Request::new(
            6,
            RequestBody::Reset {
                session: id,
                seq: 40,
                seed: Some(9),
                scenario_json: Some("free-p30".into()),
            },
        ),
        0.0,
    );
    let r2 = s.handle(
        Request::new(
            7,
            RequestBody::Reset {
                session: id,
                seq: 40,
                seed: Some(9),
                scenario_json: Some("free-p30".into()),
            },
        ),
        0.0,
    );
    assert!(matches!(r1.body, ResponseBody::Reset(_)));
    assert_eq!(r1.body, r2.body);
    assert_eq!(
        error(&s.handle(
            Request::new(
                8,
                RequestBody::Step {
                    session: id,
                    seq: 40,
                    action: vec![0.0; 3]
                }
            ),
            0.0
        ))
        .kind,
        ErrorKind::SequenceMismatch
    );
    assert_eq!(s.seq_of(&id), Some(41));
    // A failed request does not move the number: the same seq then succeeds.
    assert_eq!(
        error(&s.handle(
            Request::new(
                9,
                RequestBody::Step {
                    session: id,
                    seq: 41,
                    action: vec![2.0, 0.0, 0.0]
                }
            ),
            0.0
        ))
        .kind,
        ErrorKind::ActionOutOfRange
    );
    assert!(matches!(
        s.handle(
            Request::new(
                9,
                RequestBody::Step {
                    session: id,
                    seq: 41,
                    action: vec![0.0; 3]
                }
            ),
            0.0
        )
        .body,
        ResponseBody::Step(_)
    ));
    // In a batch, each op's own number; a retried batch is answered from the caches.
    let other = create(&s, "free-0", 1);
    let ops = vec![
        BatchOp::Step {
            session: id,
            seq: 42,
            action: vec![0.1; 3],
        },
        BatchOp::Step {
            session: other,
            seq: 0,
            action: vec![0.1; 3],
        },
    ];
    let b1 = s.handle(
        Request::new(11, RequestBody::Batch { ops: ops.clone() }),
        0.0,
    );
    let b2 = s.handle(Request::new(12, RequestBody::Batch { ops }), 0.0);
    assert_eq!(b1.body, b2.body);
    assert_eq!((s.seq_of(&id), s.seq_of(&other)), (Some(43), Some(1)));
}

/// A handler that panics gets an `Internal` reply, the session it poisoned is closed, the
/// other sessions and the reaper go on.
#[test]
fn a_panicking_handler_gets_an_internal_error_and_the_server_goes_on() {
    let mut s = server(Limits {
        session_ttl_s: 10.0,
        ..Limits::default()
    });
    s.inject_panic_on_seed(666);
    let a = create(&s, "", 0);
    let b = create(&s, "", 1);
    let r = s.handle(
        Request::new(
            1,
            RequestBody::CreateSession {
                scenario_json: String::new(),
                mode: ActionMode::Direct,
                seed: 666,
            },
        ),
        0.0,
    );
    assert_eq!(error(&r).kind, ErrorKind::Internal);
    assert_eq!(s.len(), 2);
    // A reset that panics while holding session a's lock: a is closed, b is untouched.
    let r = s.handle(
        Request::new(
            2,
            RequestBody::Reset {
                session: a,
                seq: 0,
                seed: Some(666),
                scenario_json: None,
            },
        ),
        0.0,
    );
    assert_eq!(error(&r).kind, ErrorKind::Internal);
    assert!(
        error(&r).message.contains("1 session(s) closed"),
        "{}",
        error(&r).message
    );
    assert_eq!(
        error(&s.handle(
            Request::new(
                3,
                RequestBody::Step {
                    session: a,
                    seq: 0,
                    action: vec![0.0; 3]
                }
            ),
            0.0
        ))
        .kind,
        ErrorKind::UnknownSession
    );
    assert!(matches!(
        s.handle(
            Request::new(
                4,
                RequestBody::Step {
                    session: b,
                    seq: 0,
                    action: vec![0.0; 3]
                }
            ),
            0.0
        )
        .body,
        ResponseBody::Step(_)
    ));
    // The same in a parallel batch: the panicking op's session closes, the others answer.
    let ids: Vec<SessionId> = (0..40).map(|k| create(&s, "", 100 + k)).collect();
    let mut ops: Vec<BatchOp> = ids
        .iter()
        .map(|id| BatchOp::Step {
            session: *id,
            seq: 0,
            action: vec![0.0; 3],
        })
        .collect();
    ops[7] = BatchOp::Reset {
        session: ids[7],
        seq: 0,
        seed: Some(666),
        scenario_json: None,
    };
    let r = s.handle(Request::new(5, RequestBody::Batch { ops }), 0.0);
    assert_eq!(error(&r).kind, ErrorKind::Internal);
    assert_eq!(s.seq_of(&ids[7]), None, "the poisoned session is closed");
    // The reaper still reclaims.
    let live = s.len();
    assert_eq!(s.reclaim(100.0), live);
    assert!(s.is_empty());
}

/// No reply exceeds the wire limit: a batch whose reply could is refused before any work.
#[test]
fn replies_that_could_exceed_the_wire_limit_are_refused() {
    let s = server(Limits {
        max_batch: 100_000,
        ..Limits::default()
    });
    let id = create(&s, "", 0);
    let ops = vec![
        BatchOp::Step {
            session: id,
            seq: 0,
            action: vec![0.0; 3]
        };
        20_000
    ];
    let bytes = s.handle_bytes(&encode(&Request::new(1, RequestBody::Batch { ops })), 0.0);
    assert!(bytes.len() <= MAX_MESSAGE_BYTES);
    let r = decode_response(&bytes).unwrap();
    assert_eq!(error(&r).kind, ErrorKind::ReplyTooLarge);
    assert_eq!(s.seq_of(&id), Some(0), "nothing was done");
    // With the default limits the largest batch fits (the bound is not reachable); one
    // client may hold them all here.
    let s = server(Limits {
        max_sessions_per_client: Limits::default().max_sessions,
        ..Limits::default()
    });
    let ids: Vec<SessionId> = (0..Limits::default().max_batch)
        .map(|k| {
            create(
                &s,
                &format!(r#"{{"name": "{}"}}"#, "n".repeat(128)),
                k as u64,
            )
        })
        .collect();
    let ops: Vec<BatchOp> = ids
        .iter()
        .map(|id| BatchOp::Reset {
            session: *id,
            seq: 0,
            seed: None,
            scenario_json: None,
        })
        .collect();
    let bytes = s.handle_bytes(&encode(&Request::new(2, RequestBody::Batch { ops })), 0.0);
    assert!(bytes.len() <= MAX_MESSAGE_BYTES);
    assert!(
        matches!(decode_response(&bytes).unwrap().body, ResponseBody::Batch(v) if v.iter().all(|r| matches!(r, BatchResult::Reset(_))))
    );
}

/// The version is read before the body: a request of another version with a garbage body
/// gets `VersionMismatch` with its own id.
#[test]
fn the_version_is_checked_before_the_body() {
    let s = server(Limits::default());
    let mut b = 1u32.to_le_bytes().to_vec();
    b.extend(0xabcdu64.to_le_bytes());
    b.extend([0xff; 9]);
    let r = decode_response(&s.handle_bytes(&b, 0.0)).unwrap();
    assert_eq!((r.id, error(&r).kind), (0xabcd, ErrorKind::VersionMismatch));
    // Right version, garbage body: malformed, with the id.
    b[..4].copy_from_slice(&PROTOCOL_VERSION.to_le_bytes());
    let r = decode_response(&s.handle_bytes(&b, 0.0)).unwrap();
    assert_eq!(
        (r.id, error(&r).kind),
        (0xabcd, ErrorKind::MalformedMessage)
    );
    // No header: id 0.
    let r = decode_response(&s.handle_bytes(&b[..11], 0.0)).unwrap();
    assert_eq!((r.id, error(&r).kind), (0, ErrorKind::MalformedMessage));
    // An empty batch gets an empty batch.
    assert_eq!(
        s.handle(Request::new(3, RequestBody::Batch { ops: vec![] }), 0.0)
            .body,
        ResponseBody::Batch(vec![])
    );
}

/// A long request holds only its own sessions: a batch of resets of 64 sessions is held
/// inside its first op (a test hook waits there, under that session's lock, until
/// released), and meanwhile the table lock is free at every probe and another session
/// steps 200 times; released, the batch answers every op. An order of events, not a
/// timing.
#[test]
fn a_long_batch_does_not_hold_the_table_or_other_sessions() {
    use std::sync::{mpsc, Mutex};
    const HELD: u64 = 1 << 40;
    let (entered_tx, entered) = mpsc::channel::<()>();
    let (release, release_rx) = mpsc::channel::<()>();
    let (entered_tx, release_rx) = (Mutex::new(entered_tx), Mutex::new(release_rx));
    let mut s = server(Limits::default());
    s.inject_seed_hook(move |seed| {
        if seed == HELD {
            entered_tx.lock().unwrap().send(()).unwrap();
            release_rx.lock().unwrap().recv().unwrap();
        }
    });
    let s = Arc::new(s);
    let ids: Vec<SessionId> = (0..64).map(|k| create(&s, "free-0", k)).collect();
    let mine = create(&s, "free-0", 1000);
    let batch = {
        let s = s.clone();
        std::thread::spawn(move || {
            let ops = ids
                .iter()
                .enumerate()
                .map(|(k, id)| BatchOp::Reset {
                    session: *id,
                    seq: 0,
                    seed: Some(if k == 0 { HELD } else { 100 + k as u64 }),
                    scenario_json: None,
                })
                .collect();
            s.handle(Request::new(1, RequestBody::Batch { ops }), 0.0)
        })
    };
    // The batch is inside its first op.
    entered.recv().unwrap();
    for k in 0..200u64 {
        assert!(s.table_is_unlocked(), "the table is locked at probe {k}");
        let r = s.handle(
            Request::new(
                k,
                RequestBody::Step {
                    session: mine,
                    seq: k,
                    action: vec![0.0; 3],
                },
            ),
            0.0,
        );
        assert!(matches!(r.body, ResponseBody::Step(_)), "step {k}: {r:?}");
    }
    assert_eq!(s.seq_of(&mine), Some(200));
    release.send(()).unwrap();
    let r = batch.join().unwrap();
    match r.body {
        ResponseBody::Batch(v) => {
            assert_eq!(v.len(), 64);
            assert!(
                v.iter().all(|x| matches!(x, BatchResult::Reset(_))),
                "{v:?}"
            );
        }
        other => panic!("{other:?}"),
    }
}

/// Fuzz: 100,000 seeded requests (random bytes, mutated valid requests, valid requests
/// with hostile fields and sequence numbers around the right one): every
/// reply is a typed response within the wire limit that echoes a readable id, no handler
/// panics (no `Internal`), and a watched session stays bit-identical to an in-process
/// episode throughout.
#[test]
fn fuzz_100k_requests_every_reply_typed() {
    let s = server(Limits {
        max_sessions: 64,
        ..Limits::default()
    });
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x11);
    let watched = create(&s, "gravel-p30", 3);
    let (mut local, _) = Episode::new(Scenario::preset("gravel-p30").unwrap(), 3).unwrap();
    let mut watched_seq = 0u64;
    let mut pool: Vec<SessionId> = (0..8).map(|k| create(&s, "", k)).collect();
    let scenarios = [
        "",
        "free-0",
        "gravel-m30",
        "nope",
        "{",
        r#"{"preset": 3}"#,
        r#"{"plant": {"integrator": {"control_period_s": 1e-9}}}"#,
        r#"{"plant": {"hydraulics": {"bulk_modulus_pa": 1e15}}}"#,
        r#"{"line": {"duration_s": 3600}}"#,
        r#"{"line": {"incline_deg": 80}}"#,
        r#"{"payload_kg": -1}"#,
        r#"{"plant": {"integrator": {"substeps": 4294967295}}}"#,
        r#"{"name": "ü", "settle_s": 0}"#,
    ];
    let started = Instant::now();
    let n = 100_000u64;
    let mut kinds = std::collections::HashMap::<String, u64>::new();
    for k in 0..n {
        let id: u64 = rng.random();
        let session = if rng.random_bool(0.9) {
            pool[rng.random_range(0..pool.len())]
        } else {
            rng.random()
        };
        let near = |rng: &mut rand_chacha::ChaCha8Rng, seq: u64| {
            seq.wrapping_add(rng.random_range(0..4u64)).wrapping_sub(1)
        };
        let cur = s.seq_of(&session).unwrap_or(0);
        let action: Vec<f64> = match rng.random_range(0..10) {
            0 => vec![f64::NAN, 0.0, 0.0],
            1 => vec![0.0; rng.random_range(0..6)],
            2 => vec![rng.random_range(-3.0..3.0), 0.0, 0.0],
            _ => (0..3).map(|_| rng.random_range(-1.0..=1.0)).collect(),
        };
        let scenario = scenarios[rng.random_range(0..scenarios.len())].to_string();
        let body = match rng.random_range(0..100) {
            0..=1 => RequestBody::CreateSession {
                scenario_json: scenario,
                mode: if rng.random_bool(0.5) {
                    ActionMode::Direct
                } else {
                    ActionMode::Residual
                },
                seed: rng.random(),
            },
            2..=3 => RequestBody::Reset {
                session,
                seq: near(&mut rng, cur),
                seed: rng.random_bool(0.5).then(|| rng.random()),
                scenario_json: rng.random_bool(0.5).then_some(scenario),
            },
            4 => RequestBody::Close { session },
            5 => RequestBody::ListSessions,
            6 => RequestBody::Spec,
            7..=12 => RequestBody::Batch {
                ops: (0..rng.random_range(0..40))
                    .map(|_| {
                        let sid = pool[rng.random_range(0..pool.len())];
                        let c = s.seq_of(&sid).unwrap_or(0);
                        if rng.random_bool(0.05) {
                            BatchOp::Reset {
                                session: sid,
                                seq: near(&mut rng, c),
                                seed: None,
                                scenario_json: None,
                            }
                        } else {
                            BatchOp::Step {
                                session: sid,
                                seq: near(&mut rng, c),
                                action: action.clone(),
                            }
                        }
                    })
                    .collect(),
            },
            _ => RequestBody::Step {
                session,
                seq: near(&mut rng, cur),
                action,
            },
        };
        let mut bytes = encode(&Request {
            version: if rng.random_bool(0.01) {
                rng.random()
            } else {
                PROTOCOL_VERSION
            },
            id,
            body,
        });
        match rng.random_range(0..20) {
            0 => bytes = (0..rng.random_range(0..64)).map(|_| rng.random()).collect(),
            1 => {
                let p = rng.random_range(0..bytes.len());
                bytes[p] = rng.random();
            }
            2 => bytes.truncate(rng.random_range(0..bytes.len())),
            _ => {}
        }
        let reply = s.handle_bytes(&bytes, k as f64 * 1e-3);
        assert!(reply.len() <= MAX_MESSAGE_BYTES);
        let r = decode_response(&reply)
            .unwrap_or_else(|e| panic!("request {k}: reply does not decode: {e}"));
        if let Some((_, hid)) = decode_header(&bytes) {
            assert_eq!(r.id, hid, "request {k}: id echoed");
        }
        if let ResponseBody::Error(e) = &r.body {
            assert_ne!(
                e.kind,
                ErrorKind::Internal,
                "request {k}: a handler panicked: {}",
                e.message
            );
            *kinds.entry(format!("{:?}", e.kind)).or_default() += 1;
        }
        if let ResponseBody::Created { session, .. } = r.body {
            if pool.len() < 32 {
                pool.push(session);
            } else {
                s.handle(Request::new(0, RequestBody::Close { session }), 0.0);
            }
        }
        pool.retain(|id| s.seq_of(id).is_some());
        if pool.len() < 4 {
            pool.push(create(&s, "", k));
        }
        // The watched session steps alongside, untouched by the hostile traffic.
        if k % 50 == 0 && !local.ended() {
            let a = [0.2 * (k as f64 * 1e-3).sin(), 0.3, -0.1];
            let r = s.handle(
                Request::new(
                    k,
                    RequestBody::Step {
                        session: watched,
                        seq: watched_seq,
                        action: a.to_vec(),
                    },
                ),
                k as f64 * 1e-3,
            );
            watched_seq += 1;
            let l = local.step(&a).unwrap();
            match r.body {
                ResponseBody::Step(r) => {
                    assert_eq!(r.obs, l.obs.to_vec(), "watched session at request {k}")
                }
                other => panic!("watched session at request {k}: {other:?}"),
            }
        }
    }
    eprintln!(
        "fuzz: {n} requests in {:?}; error kinds {kinds:?}",
        started.elapsed()
    );
    for k in [
        "MalformedMessage",
        "SequenceMismatch",
        "UnknownSession",
        "InvalidScenario",
        "LimitExceeded",
        "VersionMismatch",
        "NonFiniteAction",
        "WrongActionLength",
        "ActionOutOfRange",
    ] {
        assert!(
            kinds.get(k).copied().unwrap_or(0) > 0,
            "the fuzz reached {k}"
        );
    }
}
