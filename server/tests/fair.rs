//! Fair shares between clients (in process): per-client session quota, `ListSessions`
//! shows a client its own sessions, a failing request renews no idle clock, the per-client
//! cap on requests in flight, the structured `expected_seq` of `SequenceMismatch`, and the
//! negative golden vectors' replies.

use excavator_baselines::BaselineConfig;
use excavator_protocol::*;
use excavator_server::fair::with_between_slices;
use excavator_server::{ClientId, FairQueue, InFlight, Limits, Sessions};

fn server(limits: Limits) -> Sessions {
    Sessions::new("test", limits, BaselineConfig::default())
}

fn client(name: &str) -> ClientId {
    ClientId::from_bytes(name.as_bytes())
}

fn create_as(s: &Sessions, c: &ClientId, seed: u64, now: f64) -> ResponseBody {
    s.handle_as(
        c,
        Request::new(
            1,
            RequestBody::CreateSession {
                scenario_json: String::new(),
                mode: ActionMode::Direct,
                seed,
            },
        ),
        now,
    )
    .body
}

fn created(b: ResponseBody) -> SessionId {
    match b {
        ResponseBody::Created { session, .. } => session,
        other => panic!("expected Created, got {other:?}"),
    }
}

fn error(b: &ResponseBody) -> &ErrorReply {
    match b {
        ResponseBody::Error(e) => e,
        other => panic!("expected an error, got {other:?}"),
    }
}

fn list(s: &Sessions, c: &ClientId) -> Vec<SessionInfo> {
    match s
        .handle_as(c, Request::new(2, RequestBody::ListSessions), 0.0)
        .body
    {
        ResponseBody::Sessions(v) => v,
        other => panic!("{other:?}"),
    }
}

fn step(s: &Sessions, id: SessionId, seq: u64, action: Vec<f64>, now: f64) -> ResponseBody {
    s.handle(
        Request::new(
            3,
            RequestBody::Step {
                session: id,
                seq,
                action,
            },
        ),
        now,
    )
    .body
}

#[test]
fn a_client_at_its_session_quota_is_refused_and_another_is_not() {
    let s = server(Limits {
        max_sessions: 6,
        max_sessions_per_client: 3,
        ..Limits::default()
    });
    let (a, b) = (client("a"), client("b"));
    let mine: Vec<SessionId> = (0..3).map(|k| created(create_as(&s, &a, k, 0.0))).collect();
    let e = create_as(&s, &a, 9, 0.0);
    assert_eq!(error(&e).kind, ErrorKind::QuotaExceeded, "{e:?}");
    assert!(error(&e).message.contains("max_sessions_per_client"));
    // Another client is not refused.
    let theirs = created(create_as(&s, &b, 10, 0.0));
    // Closing one of a's sessions frees a place in a's quota.
    let closed = s.handle_as(
        &a,
        Request::new(4, RequestBody::Close { session: mine[0] }),
        0.0,
    );
    assert_eq!(closed.body, ResponseBody::Closed);
    created(create_as(&s, &a, 11, 0.0));
    // A full server says ServerFull, which comes before the client's quota.
    created(create_as(&s, &b, 12, 0.0));
    created(create_as(&s, &b, 13, 0.0));
    assert_eq!(s.len(), 6);
    assert_eq!(
        error(&create_as(&s, &a, 14, 0.0)).kind,
        ErrorKind::ServerFull
    );
    assert_eq!(
        error(&create_as(&s, &b, 14, 0.0)).kind,
        ErrorKind::ServerFull
    );
    assert!(list(&s, &b).iter().any(|i| i.session == theirs));
}

#[test]
fn list_sessions_shows_a_client_its_own_sessions_with_their_ids() {
    let s = server(Limits::default());
    let (a, b) = (client("a"), client("b"));
    let mut mine: Vec<SessionId> = (0..3).map(|k| created(create_as(&s, &a, k, 0.0))).collect();
    let theirs = created(create_as(&s, &b, 7, 0.0));
    let mut listed: Vec<SessionId> = list(&s, &a).iter().map(|i| i.session).collect();
    mine.sort();
    listed.sort();
    assert_eq!(listed, mine);
    let other: Vec<SessionId> = list(&s, &b).iter().map(|i| i.session).collect();
    assert_eq!(other, vec![theirs]);
    assert!(list(&s, &ClientId::anonymous()).is_empty());
    assert!(list(&s, &client("c")).is_empty());
}

#[test]
fn a_failing_request_does_not_renew_a_sessions_idle_clock() {
    let s = server(Limits {
        session_ttl_s: 10.0,
        ..Limits::default()
    });
    let c = ClientId::anonymous();
    let kept = created(create_as(&s, &c, 0, 0.0));
    let lapsed = created(create_as(&s, &c, 1, 0.0));
    // At t = 8: `kept` steps; `lapsed` gets a failing step, a failing reset and a failing
    // batch (wrong seq, wrong length, bad action), each of which names it.
    assert!(matches!(
        step(&s, kept, 0, vec![0.0; 3], 8.0),
        ResponseBody::Step(_)
    ));
    for (seq, action) in [(5, vec![0.0; 3]), (0, vec![0.0; 2]), (0, vec![2.0; 3])] {
        let e = step(&s, lapsed, seq, action.clone(), 8.0);
        assert!(matches!(e, ResponseBody::Error(_)), "{e:?}");
        let b = s.handle(
            Request::new(
                5,
                RequestBody::Batch {
                    ops: vec![
                        BatchOp::Step {
                            session: lapsed,
                            seq,
                            action,
                        },
                        BatchOp::Reset {
                            session: lapsed,
                            seq: 9,
                            seed: None,
                            scenario_json: None,
                        },
                    ],
                },
            ),
            8.0,
        );
        match b.body {
            ResponseBody::Batch(r) => {
                assert!(r.iter().all(|x| matches!(x, BatchResult::Err(_))), "{r:?}")
            }
            other => panic!("{other:?}"),
        }
    }
    // At t = 12, `lapsed` (last success at 0) is reclaimed; `kept` (at 8) is not.
    assert_eq!(s.reclaim(12.0), 1);
    assert_eq!(
        error(&step(&s, lapsed, 0, vec![0.0; 3], 12.0)).kind,
        ErrorKind::UnknownSession
    );
    assert!(matches!(
        step(&s, kept, 1, vec![0.0; 3], 12.0),
        ResponseBody::Step(_)
    ));
}

#[test]
fn sequence_mismatch_carries_the_sessions_seq_in_its_field() {
    let s = server(Limits::default());
    let id = created(create_as(&s, &ClientId::anonymous(), 0, 0.0));
    // A fresh session: nothing to repeat, and no "seq 18446744073709551615" in the text.
    for bad in [1, 5, u64::MAX - 1] {
        let b = step(&s, id, bad, vec![0.0; 3], 0.0);
        let e = error(&b);
        assert_eq!(
            (e.kind, e.expected_seq),
            (ErrorKind::SequenceMismatch, Some(0))
        );
        assert!(!e.message.contains(&u64::MAX.to_string()), "{}", e.message);
    }
    // u64::MAX is not "one less" than 0 on a fresh session.
    let e = step(&s, id, u64::MAX, vec![0.0; 3], 0.0);
    assert_eq!(error(&e).expected_seq, Some(0));
    for k in 0..3 {
        assert!(matches!(
            step(&s, id, k, vec![0.0; 3], 0.0),
            ResponseBody::Step(_)
        ));
    }
    let b = step(&s, id, 7, vec![0.0; 3], 0.0);
    assert_eq!(error(&b).expected_seq, Some(3));
    // A reset that repeats a step's number is a mismatch too, with the field set.
    let r = s.handle(
        Request::new(
            6,
            RequestBody::Reset {
                session: id,
                seq: 2,
                seed: None,
                scenario_json: None,
            },
        ),
        0.0,
    );
    let e = error(&r.body);
    assert_eq!(
        (e.kind, e.expected_seq),
        (ErrorKind::SequenceMismatch, Some(3))
    );
    // Every other error kind leaves the field empty.
    let b = step(&s, id, 3, vec![0.0; 2], 0.0);
    assert_eq!(
        (error(&b).kind, error(&b).expected_seq),
        (ErrorKind::WrongActionLength, None)
    );
    let b = step(&s, [0; 16], 0, vec![0.0; 3], 0.0);
    assert_eq!(error(&b).expected_seq, None);
}

#[test]
fn one_client_with_128_requests_in_flight_holds_its_cap_and_the_other_is_let_in() {
    let gate = InFlight::new(Limits::default().max_in_flight_per_client);
    let (a, b) = (client("a"), client("b"));
    let held: Vec<_> = (0..128).filter_map(|_| gate.try_acquire(&a)).collect();
    assert_eq!(held.len(), 32, "a holds its cap, the other 96 are refused");
    assert_eq!(gate.of(&a), 32);
    // Each place knows how many of its client's were in flight with it (what
    // `transport::sparse` reads): a's 1 to 32, b's first alone.
    let counts: Vec<usize> = held.iter().map(|p| p.held()).collect();
    assert_eq!(counts, (1..=32).collect::<Vec<_>>());
    let theirs = gate.try_acquire(&b).expect("b is let in beside a's flood");
    assert_eq!(gate.of(&b), 1);
    assert_eq!(theirs.held(), 1);
    drop(held);
    assert_eq!(gate.of(&a), 0, "a's places come back with its replies");
    assert!(gate.try_acquire(&a).is_some());
    drop(theirs);
    assert_eq!(gate.of(&b), 0);
}

#[test]
fn the_negative_golden_vectors_get_their_documented_replies() {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../protocol/golden/malformed.json");
    let file: Vec<serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    assert!(file.len() >= 10);
    let s = server(Limits::default());
    for v in &file {
        let hex = v["hex"].as_str().unwrap();
        let bytes: Vec<u8> = (0..hex.len())
            .step_by(2)
            .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap())
            .collect();
        let r = decode_response(&s.handle_bytes(&bytes, 0.0)).unwrap();
        let name = v["name"].as_str().unwrap();
        assert_eq!(r.id, v["reply_id"].as_u64().unwrap(), "{name}");
        assert_eq!(
            format!("{:?}", error(&r.body).kind),
            v["reply_kind"].as_str().unwrap(),
            "{name}"
        );
    }
    assert!(s.is_empty());
}

#[test]
fn the_queues_serve_clients_round_robin() {
    let q = FairQueue::new(8);
    let (a, b, c) = (client("a"), client("b"), client("c"));
    for k in 0..5 {
        assert_eq!(q.push(&a, ("a", k)), Ok(None));
    }
    assert_eq!(q.push(&b, ("b", 0)), Ok(None));
    assert_eq!(q.push(&c, ("c", 0)), Ok(None));
    assert_eq!(q.push(&b, ("b", 1)), Ok(None));
    // Full: C's second request takes the place of A's newest (A has 5 waiting, C 1).
    assert_eq!(q.push(&c, ("c", 1)), Ok(Some(("a", 4))));
    assert_eq!(q.len(), 8);
    let order: Vec<(&str, i32)> = (0..8).map(|_| q.pop().unwrap()).collect();
    // B's first request waits for one of A's, not for A's five.
    assert_eq!(
        order,
        vec![
            ("a", 0),
            ("b", 0),
            ("c", 0),
            ("a", 1),
            ("b", 1),
            ("c", 1),
            ("a", 2),
            ("a", 3)
        ]
    );
    assert!(q.is_empty());
    // Closed: the waiting ones are still handed out, new ones are refused, then `None`.
    assert_eq!(q.push(&a, ("a", 9)), Ok(None));
    q.close();
    assert_eq!(q.push(&b, ("b", 9)), Err(("b", 9)));
    assert_eq!(q.pop(), Some(("a", 9)));
    assert_eq!(q.pop(), None);
}

/// A full queue refuses a client only when no other client has two more waiting than it
/// would: with 3 or 16 busy clients filling the queue, a client with one request at a
/// time is never refused, and its request is served after at most one of each other
/// client's.
#[test]
fn a_full_queue_makes_room_for_a_client_below_its_share() {
    for busy in [3usize, 16] {
        let q = FairQueue::new(64);
        let clients: Vec<ClientId> = (0..busy).map(|k| client(&format!("busy{k}"))).collect();
        let sparse = client("sparse");
        let mut refused_busy = 0;
        for round in 0..200 {
            // Each busy client tries to queue 32 more (its in-flight cap).
            for (k, c) in clients.iter().enumerate() {
                for j in 0..32 {
                    match q.push(c, (k, round * 32 + j)) {
                        Ok(None) => {}
                        Ok(Some(_)) | Err(_) => refused_busy += 1,
                    }
                }
            }
            assert_eq!(q.len(), 64, "the queue holds its capacity, no more");
            // The sparse client's one request: admitted, by taking a busy client's place.
            let taken = q.push(&sparse, (usize::MAX, round));
            assert!(
                matches!(taken, Ok(Some((k, _))) if k < busy),
                "{busy} busy clients: the sparse client's request was refused in round {round}"
            );
            // It is served after at most one request of each other client.
            let mut before = 0;
            loop {
                let (k, _) = q.pop().unwrap();
                if k == usize::MAX {
                    break;
                }
                before += 1;
            }
            assert!(before <= busy, "{busy} busy clients: {before} served first");
        }
        assert!(refused_busy > 0, "the busy clients were over their share");
    }
    // At equal shares the newcomer is the one refused (no place is taken for nothing).
    let q = FairQueue::new(2);
    let (a, b) = (client("a"), client("b"));
    assert_eq!(q.push(&a, 0), Ok(None));
    assert_eq!(q.push(&b, 1), Ok(None));
    assert_eq!(q.push(&b, 2), Err(2));
    assert_eq!(q.push(&client("c"), 3), Err(3));
}

#[test]
fn a_worker_between_slices_takes_another_clients_request_first() {
    let q = FairQueue::new(8);
    let (a, b) = (client("a"), client("b"));
    q.push(&a, ("a", 0)).unwrap();
    q.push(&a, ("a", 1)).unwrap();
    assert_eq!(q.pop_other(&a), None, "only a's own are waiting");
    q.push(&b, ("b", 0)).unwrap();
    assert_eq!(q.pop_other(&a), Some(("b", 0)));
    assert_eq!(q.pop_other(&a), None);
    assert_eq!(q.len(), 2);
}

#[test]
fn a_long_batch_runs_in_slices_and_serves_the_hook_between_them() {
    use std::cell::Cell;
    use std::rc::Rc;
    let s = server(Limits::default());
    let c = ClientId::anonymous();
    let ids: Vec<SessionId> = (0..200)
        .map(|k| created(create_as(&s, &c, k, 0.0)))
        .collect();
    let batch = |n: usize, seq: u64| {
        Request::new(
            7,
            RequestBody::Batch {
                ops: ids[..n]
                    .iter()
                    .map(|id| BatchOp::Step {
                        session: *id,
                        seq,
                        action: vec![0.1, 0.0, 0.0],
                    })
                    .collect(),
            },
        )
    };
    let calls = Rc::new(Cell::new(0));
    let counted = calls.clone();
    let hook: Rc<dyn Fn()> = Rc::new(move || counted.set(counted.get() + 1));
    // 200 ops: slices of 64, 64, 64, 8, so the hook runs 3 times; every op is applied.
    let r = with_between_slices(hook.clone(), || s.handle(batch(200, 0), 0.0));
    match r.body {
        ResponseBody::Batch(v) => {
            assert_eq!(v.len(), 200);
            assert!(v.iter().all(|x| matches!(x, BatchResult::Step(_))));
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(calls.get(), 3);
    // One slice: no call. Without a hook (the in-process API): none either.
    with_between_slices(hook, || s.handle(batch(64, 1), 0.0));
    assert_eq!(calls.get(), 3);
    s.handle(batch(200, 1), 0.0);
    assert_eq!(calls.get(), 3);
    // The last batch retried the first 64 (answered from their caches) and stepped the
    // others: every session is at seq 2.
    assert!(ids.iter().all(|id| s.seq_of(id) == Some(2)));
}

/// A client secret names its client: another client that knows the first's session ids,
/// its zenoh id or any label cannot list, step, reset or close its sessions (each is
/// `UnknownSession`, as for an id that does not exist), alone or in a batch; a malformed
/// secret names no client.
#[test]
fn a_client_that_knows_anothers_sessions_can_neither_use_nor_see_them() {
    let s = server(Limits::default());
    let alice =
        ClientId::from_attachment(format!("secret:{}", "a1".repeat(32)).as_bytes()).unwrap();
    let mallory =
        ClientId::from_attachment(format!("secret:{}", "b2".repeat(32)).as_bytes()).unwrap();
    assert_ne!(alice, mallory);
    // The same secret is the same client, whatever the case of its digits.
    assert_eq!(
        alice,
        ClientId::from_attachment(format!("secret:{}", "A1".repeat(32)).as_bytes()).unwrap()
    );
    // No name is a secret's client: not the attachment's text, not the id it shows.
    assert_ne!(client(&format!("secret:{}", "a1".repeat(32))), alice);
    assert_ne!(client(&alice.to_string()), alice);
    for bad in [
        "secret:",
        "secret:abc",
        &format!("secret:{}", "g".repeat(32)),
        &format!("secret:{}", "a".repeat(130)),
    ] {
        assert!(
            ClientId::from_attachment(bad.as_bytes()).is_err(),
            "{bad} was taken"
        );
    }
    let ids: Vec<SessionId> = (0..2)
        .map(|k| created(create_as(&s, &alice, k, 0.0)))
        .collect();
    let as_ = |c: &ClientId, body: RequestBody| s.handle_as(c, Request::new(7, body), 0.0).body;
    assert!(list(&s, &mallory).is_empty());
    for who in [&mallory, &ClientId::anonymous(), &client("alice")] {
        let b = as_(
            who,
            RequestBody::Step {
                session: ids[0],
                seq: 0,
                action: vec![0.0; 3],
            },
        );
        assert_eq!(error(&b).kind, ErrorKind::UnknownSession, "{who}: step");
        let b = as_(
            who,
            RequestBody::Reset {
                session: ids[0],
                seq: 0,
                seed: None,
                scenario_json: None,
            },
        );
        assert_eq!(error(&b).kind, ErrorKind::UnknownSession, "{who}: reset");
        let b = as_(who, RequestBody::Close { session: ids[1] });
        assert_eq!(error(&b).kind, ErrorKind::UnknownSession, "{who}: close");
        let ops = ids
            .iter()
            .map(|id| BatchOp::Step {
                session: *id,
                seq: 0,
                action: vec![0.0; 3],
            })
            .collect();
        match as_(who, RequestBody::Batch { ops }) {
            ResponseBody::Batch(v) => {
                for r in &v {
                    assert!(
                        matches!(r, BatchResult::Err(e) if e.kind == ErrorKind::UnknownSession),
                        "{who}: batch {r:?}"
                    );
                }
            }
            other => panic!("{other:?}"),
        }
    }
    // Nothing changed: Alice's sessions are hers, at seq 0, and she steps them.
    assert_eq!(list(&s, &alice).len(), 2);
    assert_eq!(s.seq_of(&ids[0]), Some(0));
    assert!(matches!(
        as_(
            &alice,
            RequestBody::Step {
                session: ids[0],
                seq: 0,
                action: vec![0.0; 3]
            }
        ),
        ResponseBody::Step(_)
    ));
    assert!(matches!(
        as_(&alice, RequestBody::Close { session: ids[1] }),
        ResponseBody::Closed
    ));
}

/// Each identity has its own in-flight places: a client flooding under another's label or
/// with its own secret takes none of a secret client's.
#[test]
fn a_clients_in_flight_places_are_its_own() {
    let f = InFlight::new(2);
    let alice =
        ClientId::from_attachment(format!("secret:{}", "c3".repeat(32)).as_bytes()).unwrap();
    let others = [
        client(&alice.to_string()),
        client("alice"),
        ClientId::anonymous(),
    ];
    let held: Vec<_> = others
        .iter()
        .flat_map(|c| [f.try_acquire(c), f.try_acquire(c)])
        .collect();
    assert!(held.iter().all(Option::is_some));
    assert_eq!(f.of(&alice), 0);
    let mine = [f.try_acquire(&alice), f.try_acquire(&alice)];
    assert!(mine.iter().all(Option::is_some));
    assert!(f.try_acquire(&alice).is_none());
}
