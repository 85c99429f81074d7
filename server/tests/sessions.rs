//! Session handling: every request, every error kind, TTL, cap, residual mode.

use excavator_baselines::eval::run_named;
use excavator_baselines::{BaselineConfig, Residual};
use excavator_env::task::{Episode, Scenario};
use excavator_protocol::*;
use excavator_server::{Limits, Sessions};

/// The session's sequence number (0 for an unknown session).
fn seq(s: &Sessions, id: &SessionId) -> u64 {
    s.seq_of(id).unwrap_or(0)
}

fn server(limits: Limits) -> Sessions {
    Sessions::new("test", limits, BaselineConfig::default())
}

fn create(s: &Sessions, scenario: &str, mode: ActionMode, seed: u64) -> (SessionId, Vec<f64>) {
    match s
        .handle(
            Request::new(
                1,
                RequestBody::CreateSession {
                    scenario_json: scenario.into(),
                    mode,
                    seed,
                },
            ),
            0.0,
        )
        .body
    {
        ResponseBody::Created { session, episode } => (session, episode.obs),
        other => panic!("create failed: {other:?}"),
    }
}

/// One step of session `id` at its current sequence number (request id `k`, time `now`);
/// panics unless the reply is a step.
fn step(s: &Sessions, id: &SessionId, action: &[f64], k: u64, now: f64) -> StepReply {
    match s
        .handle(
            Request::new(
                k,
                RequestBody::Step {
                    session: *id,
                    seq: seq(s, id),
                    action: action.to_vec(),
                },
            ),
            now,
        )
        .body
    {
        ResponseBody::Step(r) => r,
        other => panic!("{other:?}"),
    }
}

fn kind(r: &Response) -> ErrorKind {
    match &r.body {
        ResponseBody::Error(e) => e.kind,
        other => panic!("expected an error, got {other:?}"),
    }
}

#[test]
fn a_session_steps_bit_identically_to_the_episode_in_process() {
    let s = server(Limits::default());
    let (id, obs0) = create(&s, "gravel-0", ActionMode::Direct, 5);
    let (mut ep, local0) = Episode::new(Scenario::preset("gravel-0").unwrap(), 5).unwrap();
    assert_eq!(obs0, local0.to_vec());
    for k in 0..300 {
        let u = [0.6 * (k as f64 * 0.013).sin(), 0.5, -0.4];
        let r = step(&s, &id, &u, k, 0.1);
        let l = ep.step(&u).unwrap();
        assert_eq!(r.obs, l.obs.to_vec());
        assert_eq!(r.reward.to_bits(), l.reward.to_bits());
        assert_eq!((r.terminated, r.truncated), (l.terminated, l.truncated));
        if r.terminated || r.truncated {
            break;
        }
    }
}

#[test]
fn zero_residual_equals_the_tdcsa_iss_baseline() {
    let s = server(Limits::default());
    let (id, _) = create(&s, "free-0", ActionMode::Residual, 0);
    let mut errors = Vec::new();
    loop {
        let r = step(&s, &id, &[0.0; 3], 0, 0.0);
        errors.push(r.vertical_error_m);
        if r.terminated || r.truncated {
            break;
        }
    }
    let base = run_named(
        "tdcsa-iss",
        &BaselineConfig::default(),
        &Scenario::preset("free-0").unwrap(),
        0,
        true,
    )
    .unwrap();
    let expected: Vec<f64> = base.series.iter().map(|x| x.vertical_error_m).collect();
    assert_eq!(errors.len(), expected.len());
    assert!(
        errors
            .iter()
            .zip(&expected)
            .all(|(a, b)| a.to_bits() == b.to_bits()),
        "residual 0 must reproduce the baseline exactly"
    );
    // A non-zero residual changes the trajectory.
    let (id2, _) = create(&s, "free-0", ActionMode::Residual, 0);
    let r = step(&s, &id2, &[1.0, 1.0, 1.0], 0, 0.0);
    let s3 = server(Limits::default());
    let (id3, _) = create(&s3, "free-0", ActionMode::Residual, 0);
    let r0 = step(&s3, &id3, &[0.0; 3], 0, 0.0);
    assert_ne!(r.obs, r0.obs);
}

#[test]
fn every_error_kind_is_typed_and_changes_nothing() {
    let s = server(Limits {
        max_sessions: 2,
        ..Limits::default()
    });
    let (id, _) = create(&s, "", ActionMode::Direct, 0);
    let step = |s: &Sessions, a: Vec<f64>| {
        s.handle(
            Request::new(
                9,
                RequestBody::Step {
                    session: id,
                    seq: seq(s, &id),
                    action: a,
                },
            ),
            1.0,
        )
    };
    assert_eq!(kind(&step(&s, vec![0.0; 2])), ErrorKind::WrongActionLength);
    assert_eq!(
        kind(&step(&s, vec![f64::NAN, 0.0, 0.0])),
        ErrorKind::NonFiniteAction
    );
    assert_eq!(
        kind(&step(&s, vec![1.5, 0.0, 0.0])),
        ErrorKind::ActionOutOfRange
    );
    assert_eq!(
        kind(&s.handle(
            Request::new(
                1,
                RequestBody::Step {
                    session: [7; 16],
                    seq: seq(&s, &[7; 16]),
                    action: vec![0.0; 3]
                }
            ),
            1.0
        )),
        ErrorKind::UnknownSession
    );
    assert_eq!(
        kind(&s.handle(
            Request {
                version: 99,
                id: 1,
                body: RequestBody::Spec
            },
            1.0
        )),
        ErrorKind::VersionMismatch
    );
    assert_eq!(
        kind(&s.handle(
            Request::new(
                1,
                RequestBody::CreateSession {
                    scenario_json: "gravel-99".into(),
                    mode: ActionMode::Direct,
                    seed: 0
                }
            ),
            1.0
        )),
        ErrorKind::InvalidScenario
    );
    assert_eq!(
        kind(&s.handle(
            Request::new(
                1,
                RequestBody::CreateSession {
                    scenario_json: r#"{"line": {"start_m": [12.0, 0.0]}}"#.into(),
                    mode: ActionMode::Direct,
                    seed: 0
                }
            ),
            1.0
        )),
        ErrorKind::InvalidScenario
    );
    assert_eq!(
        kind(&s.handle(
            Request::new(
                1,
                RequestBody::CreateSession {
                    scenario_json: "{not json".into(),
                    mode: ActionMode::Direct,
                    seed: 0
                }
            ),
            1.0
        )),
        ErrorKind::InvalidScenario
    );
    // The session still works after all of that, from where it was.
    match step(&s, vec![0.0; 3]).body {
        ResponseBody::Step(r) => {
            assert!((r.time_s - 0.01).abs() < 1e-12, "first step of the episode")
        }
        other => panic!("{other:?}"),
    }
    // Cap.
    create(&s, "", ActionMode::Direct, 1);
    assert_eq!(
        kind(&s.handle(
            Request::new(
                1,
                RequestBody::CreateSession {
                    scenario_json: String::new(),
                    mode: ActionMode::Direct,
                    seed: 2
                }
            ),
            1.0
        )),
        ErrorKind::ServerFull
    );
    // Malformed bytes get a reply with id 0.
    let reply = decode_response(&s.handle_bytes(&[1, 2, 3], 1.0)).unwrap();
    assert_eq!((reply.id, kind(&reply)), (0, ErrorKind::MalformedMessage));
    // Batch: each item on its own.
    let n = seq(&s, &id);
    let ops = vec![
        BatchOp::Step {
            session: id,
            seq: n,
            action: vec![0.0; 3],
        },
        BatchOp::Step {
            session: [1; 16],
            seq: 0,
            action: vec![0.0; 3],
        },
        BatchOp::Step {
            session: id,
            seq: n + 1,
            action: vec![0.0],
        },
    ];
    let batch = s.handle(Request::new(3, RequestBody::Batch { ops }), 1.0);
    match batch.body {
        ResponseBody::Batch(v) => {
            assert!(matches!(v[0], BatchResult::Step(_)));
            assert!(matches!(&v[1], BatchResult::Err(e) if e.kind == ErrorKind::UnknownSession));
            assert!(matches!(&v[2], BatchResult::Err(e) if e.kind == ErrorKind::WrongActionLength));
        }
        other => panic!("{other:?}"),
    }
    let too_big = vec![
        BatchOp::Step {
            session: id,
            seq: 0,
            action: vec![0.0; 3]
        };
        1025
    ];
    assert_eq!(
        kind(&s.handle(Request::new(4, RequestBody::Batch { ops: too_big }), 1.0)),
        ErrorKind::BatchTooLarge
    );
    // Close, then the id is unknown.
    assert!(matches!(
        s.handle(Request::new(5, RequestBody::Close { session: id }), 1.0)
            .body,
        ResponseBody::Closed
    ));
    assert_eq!(kind(&step(&s, vec![0.0; 3])), ErrorKind::UnknownSession);
}

#[test]
fn idle_sessions_are_reclaimed_after_the_ttl() {
    let s = server(Limits {
        session_ttl_s: 10.0,
        ..Limits::default()
    });
    let (a, _) = create(&s, "", ActionMode::Direct, 0);
    let (b, _) = create(&s, "", ActionMode::Direct, 1);
    // b is used at t = 8, a is not.
    assert!(matches!(
        s.handle(
            Request::new(
                1,
                RequestBody::Step {
                    session: b,
                    seq: seq(&s, &b),
                    action: vec![0.0; 3]
                }
            ),
            8.0
        )
        .body,
        ResponseBody::Step(_)
    ));
    match s
        .handle(Request::new(2, RequestBody::ListSessions), 12.0)
        .body
    {
        ResponseBody::Sessions(v) => {
            assert_eq!(v.len(), 1, "a (idle 12 s) reclaimed, b (idle 4 s) kept")
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(
        kind(&s.handle(
            Request::new(
                3,
                RequestBody::Step {
                    session: a,
                    seq: seq(&s, &a),
                    action: vec![0.0; 3]
                }
            ),
            12.0
        )),
        ErrorKind::UnknownSession
    );
}

#[test]
fn session_ids_are_distinct_and_random() {
    let s = server(Limits::default());
    let ids: Vec<SessionId> = (0..64)
        .map(|k| create(&s, "", ActionMode::Direct, k).0)
        .collect();
    let mut sorted = ids.clone();
    sorted.sort();
    sorted.dedup();
    assert_eq!(sorted.len(), ids.len());
    // 128 random bits: no id is all zeros and bytes vary across ids.
    assert!(ids.iter().all(|id| id.iter().any(|&b| b != 0)));
    // Two servers draw from independent OS-seeded generators.
    let t = server(Limits::default());
    let first = create(&t, "", ActionMode::Direct, 0).0;
    assert!(!ids.contains(&first));
}

#[test]
fn reset_restarts_with_the_same_seed_and_a_new_scenario() {
    let s = server(Limits::default());
    let (id, obs0) = create(&s, "free-0", ActionMode::Direct, 3);
    s.handle(
        Request::new(
            1,
            RequestBody::Step {
                session: id,
                seq: seq(&s, &id),
                action: vec![0.3, 0.3, 0.3],
            },
        ),
        0.0,
    );
    match s
        .handle(
            Request::new(
                2,
                RequestBody::Reset {
                    session: id,
                    seq: seq(&s, &id),
                    seed: Some(3),
                    scenario_json: None,
                },
            ),
            0.0,
        )
        .body
    {
        ResponseBody::Reset(r) => assert_eq!(r.obs, obs0),
        other => panic!("{other:?}"),
    }
    match s
        .handle(
            Request::new(
                3,
                RequestBody::Reset {
                    session: id,
                    seq: seq(&s, &id),
                    seed: None,
                    scenario_json: Some("free-p30".into()),
                },
            ),
            0.0,
        )
        .body
    {
        ResponseBody::Reset(r) => assert_ne!(r.obs, obs0),
        other => panic!("{other:?}"),
    }
    assert_eq!(
        kind(&s.handle(
            Request::new(
                4,
                RequestBody::Reset {
                    session: id,
                    seq: seq(&s, &id),
                    seed: None,
                    scenario_json: Some("nope".into())
                }
            ),
            0.0
        )),
        ErrorKind::InvalidScenario
    );
}

#[test]
fn a_large_batch_steps_in_parallel_and_matches_in_process_episodes() {
    let s = server(Limits::default());
    let n = 64;
    let ids: Vec<SessionId> = (0..n)
        .map(|k| create(&s, "free-p30", ActionMode::Direct, k as u64).0)
        .collect();
    let mut local: Vec<Episode> = (0..n)
        .map(|k| {
            Episode::new(Scenario::preset("free-p30").unwrap(), k as u64)
                .unwrap()
                .0
        })
        .collect();
    for step in 0..50 {
        let actions: Vec<Vec<f64>> = (0..n)
            .map(|k| vec![0.01 * k as f64 - 0.3, 0.5, -0.2 + 0.001 * step as f64])
            .collect();
        let ops: Vec<BatchOp> = ids
            .iter()
            .zip(&actions)
            .map(|(id, a)| BatchOp::Step {
                session: *id,
                seq: step,
                action: a.clone(),
            })
            .collect();
        let results = match s
            .handle(Request::new(step, RequestBody::Batch { ops }), 0.0)
            .body
        {
            ResponseBody::Batch(v) => v,
            other => panic!("{other:?}"),
        };
        for (k, r) in results.iter().enumerate() {
            let l = local[k].step(&actions[k]).unwrap();
            match r {
                BatchResult::Step(r) => {
                    assert_eq!(r.obs, l.obs.to_vec(), "session {k} step {step}")
                }
                other => panic!("{other:?}"),
            }
        }
    }
    assert_eq!(s.len(), n, "every session is back in the table");
}

/// A mixed batch (steps and resets, small and large) gives each op the result the same
/// request alone would give, in order; a failing op changes nothing and fails alone.
#[test]
fn batch_ops_reset_and_step_like_single_requests() {
    for n in [3usize, 40] {
        let a = server(Limits::default());
        let b = server(Limits::default());
        let ids_a: Vec<SessionId> = (0..n)
            .map(|k| create(&a, "free-0", ActionMode::Residual, k as u64).0)
            .collect();
        let ids_b: Vec<SessionId> = (0..n)
            .map(|k| create(&b, "free-0", ActionMode::Residual, k as u64).0)
            .collect();
        for round in 0..20u64 {
            let reset = |k: usize| (k as u64 + round).is_multiple_of(7);
            let action = |k: usize| vec![0.1 * ((k as f64) + round as f64).sin(), 0.0, -0.05];
            let ops: Vec<BatchOp> = ids_a
                .iter()
                .enumerate()
                .map(|(k, id)| {
                    if reset(k) {
                        BatchOp::Reset {
                            session: *id,
                            seq: round,
                            seed: Some(round),
                            scenario_json: (k == 1).then(|| "free-p30".to_string()),
                        }
                    } else {
                        BatchOp::Step {
                            session: *id,
                            seq: round,
                            action: action(k),
                        }
                    }
                })
                .collect();
            let batch = match a
                .handle(Request::new(round, RequestBody::Batch { ops }), 0.0)
                .body
            {
                ResponseBody::Batch(v) => v,
                other => panic!("{other:?}"),
            };
            assert_eq!(batch.len(), n);
            for (k, got) in batch.into_iter().enumerate() {
                let single = if reset(k) {
                    RequestBody::Reset {
                        session: ids_b[k],
                        seq: round,
                        seed: Some(round),
                        scenario_json: (k == 1).then(|| "free-p30".to_string()),
                    }
                } else {
                    RequestBody::Step {
                        session: ids_b[k],
                        seq: round,
                        action: action(k),
                    }
                };
                match (got, b.handle(Request::new(round, single), 0.0).body) {
                    (BatchResult::Step(x), ResponseBody::Step(y)) => {
                        assert_eq!(x, y, "op {k} round {round}")
                    }
                    (BatchResult::Reset(x), ResponseBody::Reset(y)) => {
                        assert_eq!(x, y, "op {k} round {round}")
                    }
                    (got, want) => panic!("op {k} round {round}: {got:?} vs {want:?}"),
                }
            }
        }
        // Bad ops fail alone: an unknown session, an invalid scenario, a wrong length.
        let ops = vec![
            BatchOp::Reset {
                session: [9; 16],
                seq: 0,
                seed: None,
                scenario_json: None,
            },
            BatchOp::Reset {
                session: ids_a[0],
                seq: 20,
                seed: None,
                scenario_json: Some("nope".into()),
            },
            BatchOp::Step {
                session: ids_a[0],
                seq: 20,
                action: vec![0.0; 2],
            },
            BatchOp::Reset {
                session: ids_a[0],
                seq: 20,
                seed: Some(1),
                scenario_json: None,
            },
        ];
        match a
            .handle(Request::new(99, RequestBody::Batch { ops }), 0.0)
            .body
        {
            ResponseBody::Batch(v) => {
                assert!(
                    matches!(&v[0], BatchResult::Err(e) if e.kind == ErrorKind::UnknownSession)
                );
                assert!(
                    matches!(&v[1], BatchResult::Err(e) if e.kind == ErrorKind::InvalidScenario)
                );
                assert!(
                    matches!(&v[2], BatchResult::Err(e) if e.kind == ErrorKind::WrongActionLength)
                );
                match &v[3] {
                    BatchResult::Reset(ResetReply { task, .. }) => {
                        assert_eq!(task.scenario, "free-0");
                        // The line is 4 m long and the tooth tip starts on it.
                        let d = ((task.line_end_m[0] - task.line_start_m[0]).powi(2)
                            + (task.line_end_m[1] - task.line_start_m[1]).powi(2))
                        .sqrt();
                        assert!((d - 4.0).abs() < 1e-12, "{d}");
                        assert!(
                            ((task.pins_m[4] - task.line_start_m[0]).powi(2)
                                + (task.pins_m[5] - task.line_start_m[1]).powi(2))
                            .sqrt()
                                < 1e-6
                        );
                        assert!((task.duration_s - 9.0).abs() < 1e-9, "{}", task.duration_s);
                    }
                    other => panic!("{other:?}"),
                }
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(a.len(), n);
    }
}

/// Scenario JSON merges over the default or over a named preset, field by field.
#[test]
fn scenario_json_overrides_fields_of_a_preset() {
    use excavator_server::parse_scenario;
    let s =
        parse_scenario(r#"{"preset": "gravel-p30", "payload_kg": 500, "line": {"length_m": 3.5}}"#)
            .unwrap();
    let mut want = Scenario::preset("gravel-p30").unwrap();
    want.payload_kg = 500.0;
    want.line.length_m = 3.5;
    assert_eq!(s, want);
    // Without a preset the base is the default scenario.
    let s = parse_scenario(r#"{"line": {"incline_deg": 12.5}}"#).unwrap();
    assert_eq!(s.line.incline_deg, 12.5);
    assert_eq!(s.line.length_m, Scenario::default().line.length_m);
    // A different contact mode replaces the preset's contact.
    let s = parse_scenario(r#"{"preset": "gravel-0", "contact": {"mode": "free_space"}}"#).unwrap();
    assert_eq!(s.contact, excavator_env::task::Contact::FreeSpace {});
    for bad in [
        r#"{"preset": "nope"}"#,
        r#"{"preset": 3}"#,
        r#"{"payload_kg": "heavy"}"#,
        r#"{"no_such_field": 1}"#,
        "{",
    ] {
        assert_eq!(
            parse_scenario(bad).unwrap_err().kind,
            ErrorKind::InvalidScenario,
            "{bad}"
        );
    }
}

/// A constant residual keeps acting: the time-delay estimate sees the applied command, so
/// the baseline does not cancel the residual as a disturbance at the next step (it only
/// corrects the tracking error that the residual causes, through its feedback gains).
#[test]
fn a_constant_residual_keeps_acting_on_the_plant() {
    const A: f64 = 0.1;
    let scale = 0.2;
    let s = server(Limits {
        residual: Residual::Command { scale },
        ..Limits::default()
    });
    let (with, _) = create(&s, "free-0", ActionMode::Residual, 0);
    let (zero, _) = create(&s, "free-0", ActionMode::Residual, 0);
    let mut diffs = Vec::new();
    for k in 0..60u64 {
        let cmd = |id: SessionId, a: f64| match s
            .handle(
                Request::new(
                    k,
                    RequestBody::Step {
                        session: id,
                        seq: seq(&s, &id),
                        action: vec![0.0, a, 0.0],
                    },
                ),
                0.0,
            )
            .body
        {
            ResponseBody::Step(r) => r.command[1],
            other => panic!("{other:?}"),
        };
        // 0.1 (a command of 0.02): with the retuned M_bar (0.003) a command residual is a
        // strong lever, and 0.5 drove the tip 0.3 m below the line within 0.6 s.
        let (cw, cz) = (cmd(with, A), cmd(zero, 0.0));
        diffs.push(cw - cz);
    }
    // The first step applies exactly the scaled residual; over the next 0.3 s at least half
    // of it is still applied on average.
    assert!((diffs[0] - A * scale).abs() < 1e-12, "{}", diffs[0]);
    let mean: f64 = diffs[1..31].iter().sum::<f64>() / 30.0;
    assert!(
        mean > 0.5 * A * scale,
        "mean applied residual over 0.3 s: {mean} (diffs {:?})",
        &diffs[..10]
    );
}
