//! Issue 20's two-client figure, measured back to back and profiled: a good client's step
//! round trips with the server otherwise idle, then beside a hostile client that holds
//! its session quota and keeps 128 requests in flight (each sent again as soon as it is
//! answered; a refused one after a pause of `pause_ms`), in `rounds` rounds over loopback
//! zenoh (server and both clients in this process, as in `excavator bench serve`). For each
//! phase: the step RTT p50 and p99 and where the good client's steps spent their time in
//! the server ([`excavator_server::profile`]: queue wait, handler, reply send; the rest of
//! the round trip is zenoh and the scheduler); the good client's resets (one per 20 steps)
//! and how many were refused.
//!
//! The hostile client runs in this process (as in `excavator bench serve`: its 128 tasks
//! and its zenoh session share this process's runtimes with the good client and the
//! server), or with `process` in a process of its own, started for each round.
//!
//! With `compare`, the odd rounds run with the scheduling classes before
//! [`excavator_server::sched`] (heavy workers at nice 10, default slices; leaving
//! `SCHED_IDLE` needs `CAP_SYS_NICE`) and the summary gives each setting's ratios.
//!
//! `cargo run --release -p excavator-server --example fair_p99 -- [rounds] [steps]
//! [flood: reset|step] [pause_ms] [process] [compare]` (defaults 5, 2000, reset, 10, this
//! process, no comparison).

use excavator_protocol::*;
use excavator_server::{profile, run, sched, Client, Limits, NetConfig, ServeConfig};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// The `q` quantile of `v` (sorted in place), s.
fn quantile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() as f64 * q) as usize).min(v.len() - 1)]
}

async fn create(c: &mut Client, mode: ActionMode, seed: u64) -> Result<SessionId, ErrorReply> {
    let body = RequestBody::CreateSession {
        scenario_json: String::new(),
        mode,
        seed,
    };
    match c.request(body).await.expect("a reply").body {
        ResponseBody::Created { session, .. } => Ok(session),
        ResponseBody::Error(e) => Err(e),
        other => panic!("{other:?}"),
    }
}

/// `n` steps of `session` one after another (a reset every 20 steps and where the episode
/// ends): the step RTTs, s, and the resets sent and refused.
async fn steps(
    c: &mut Client,
    session: SessionId,
    seq: &mut u64,
    n: usize,
) -> (Vec<f64>, usize, usize) {
    let (mut rtts, mut resets, mut refused) = (Vec::with_capacity(n), 0, 0);
    for k in 0..n {
        let action = vec![0.3 * ((k as f64) * 0.1).sin(), 0.2, -0.1];
        let t0 = Instant::now();
        let r = c
            .request(RequestBody::Step {
                session,
                seq: *seq,
                action,
            })
            .await
            .expect("a reply");
        rtts.push(t0.elapsed().as_secs_f64());
        let ended = match r.body {
            ResponseBody::Step(s) => {
                *seq += 1;
                s.terminated || s.truncated
            }
            other => panic!("step refused: {other:?}"),
        };
        if ended || k % 20 == 19 {
            resets += 1;
            let reset = RequestBody::Reset {
                session,
                seq: *seq,
                seed: None,
                scenario_json: None,
            };
            match c.request(reset).await.expect("a reply").body {
                ResponseBody::Reset(_) => *seq += 1,
                _ => refused += 1,
            }
        }
    }
    (rtts, resets, refused)
}

/// CPU time of this process's threads so far, s, summed by thread name with its digits
/// dropped (`excavator-light-0` and `-1` together), from `/proc/self/task/*/stat`.
fn cpu_by_thread() -> std::collections::BTreeMap<String, f64> {
    let tick = 100.0; // USER_HZ on Linux
    let mut out = std::collections::BTreeMap::new();
    let Ok(dir) = std::fs::read_dir("/proc/self/task") else {
        return out;
    };
    for t in dir.flatten() {
        let Ok(stat) = std::fs::read_to_string(t.path().join("stat")) else {
            continue;
        };
        let (Some(open), Some(close)) = (stat.find('('), stat.rfind(')')) else {
            continue;
        };
        let name: String = stat[open + 1..close]
            .chars()
            .filter(|c| !c.is_ascii_digit())
            .collect();
        let f: Vec<&str> = stat[close + 2..].split(' ').collect();
        let ticks: f64 = f.get(11).and_then(|u| u.parse().ok()).unwrap_or(0.0)
            + f.get(12).and_then(|s| s.parse().ok()).unwrap_or(0.0);
        *out.entry(name).or_insert(0.0) += ticks / tick;
    }
    out
}

/// Run-queue waits of this process's threads so far, by thread name with its digits
/// dropped: the time they were runnable but waiting for a core, s, and how many times they
/// were put on a core, from `/proc/self/task/*/schedstat`.
fn waits_by_thread() -> std::collections::BTreeMap<String, (f64, f64)> {
    let mut out = std::collections::BTreeMap::new();
    let Ok(dir) = std::fs::read_dir("/proc/self/task") else {
        return out;
    };
    for t in dir.flatten() {
        let comm = std::fs::read_to_string(t.path().join("comm")).unwrap_or_default();
        let name: String = comm
            .trim()
            .chars()
            .filter(|c| !c.is_ascii_digit())
            .collect();
        let Ok(stat) = std::fs::read_to_string(t.path().join("schedstat")) else {
            continue;
        };
        let v: Vec<f64> = stat
            .split_whitespace()
            .filter_map(|x| x.parse().ok())
            .collect();
        if let [_, wait_ns, slices] = v[..] {
            let e = out.entry(name).or_insert((0.0, 0.0));
            e.0 += wait_ns * 1e-9;
            e.1 += slices;
        }
    }
    out
}

/// The mean run-queue wait per time on a core between two [`waits_by_thread`] readings,
/// us, of the threads that ran at least 100 times.
fn waits_between(
    a: &std::collections::BTreeMap<String, (f64, f64)>,
    b: &std::collections::BTreeMap<String, (f64, f64)>,
) -> String {
    let parts: Vec<String> = b
        .iter()
        .filter_map(|(k, (w, n))| {
            let (w0, n0) = a.get(k).copied().unwrap_or((0.0, 0.0));
            let n = n - n0;
            (n >= 100.0).then(|| format!("{k} {:.0}", (w - w0) / n * 1e6))
        })
        .collect();
    parts.join(", ")
}

/// CPU time of process `pid` so far (all its threads), s, from `/proc/PID/stat`.
fn cpu_of(pid: u32) -> f64 {
    let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
        return 0.0;
    };
    let Some(close) = stat.rfind(')') else {
        return 0.0;
    };
    let f: Vec<&str> = stat[close + 2..].split(' ').collect();
    let t = |i: usize| f.get(i).and_then(|u| u.parse::<f64>().ok()).unwrap_or(0.0);
    (t(11) + t(12)) / 100.0
}

/// The whole machine's busy CPU time so far (all cores, everything but idle and iowait), s,
/// from `/proc/stat`.
fn machine_busy() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/stat") else {
        return 0.0;
    };
    let Some(line) = stat.lines().next() else {
        return 0.0;
    };
    let v: Vec<f64> = line
        .split_whitespace()
        .skip(1)
        .filter_map(|x| x.parse().ok())
        .collect();
    let total: f64 = v.iter().take(8).sum();
    let idle = v.get(3).copied().unwrap_or(0.0) + v.get(4).copied().unwrap_or(0.0);
    (total - idle) / 100.0
}

/// The CPU used between two [`cpu_by_thread`] readings, as cores (CPU s / wall s).
fn cpu_used(
    a: &std::collections::BTreeMap<String, f64>,
    b: &std::collections::BTreeMap<String, f64>,
    wall_s: f64,
) -> String {
    let mut v: Vec<(String, f64)> = b
        .iter()
        .map(|(k, x)| (k.clone(), (x - a.get(k).copied().unwrap_or(0.0)) / wall_s))
        .filter(|(_, c)| *c >= 0.01)
        .collect();
    v.sort_by(|x, y| y.1.total_cmp(&x.1));
    let total: f64 = v.iter().map(|x| x.1).sum();
    let parts: Vec<String> = v.iter().map(|(k, c)| format!("{k} {c:.2}")).collect();
    format!("{total:.2} cores: {}", parts.join(", "))
}

/// The good client's light requests' server-side times (queue, handler, reply) at p50 and
/// p99, us, and the refusals the callback sent, from the profile.
fn server_side(good: &excavator_server::ClientId) -> String {
    let samples = profile::take();
    let mine: Vec<_> = samples
        .iter()
        .filter(|s| &s.client == good && !s.heavy && !s.refused)
        .collect();
    let col = |f: &dyn Fn(&profile::Sample) -> f64| {
        let mut v: Vec<f64> = mine.iter().map(|s| f(s)).collect();
        format!(
            "{:.0}/{:.0}",
            quantile(&mut v, 0.5) * 1e6,
            quantile(&mut v, 0.99) * 1e6
        )
    };
    let queue = col(&|s| s.queue_s);
    let handle = col(&|s| s.handle_s);
    let reply = col(&|s| s.reply_s);
    let mut refused: Vec<f64> = samples
        .iter()
        .filter(|s| s.refused)
        .map(|s| s.reply_s)
        .collect();
    let refusals = refused.len();
    let refusal_s: f64 = refused.iter().sum();
    let refusal = format!(
        "{:.0}/{:.0} us, {:.3} s in all",
        quantile(&mut refused, 0.5) * 1e6,
        quantile(&mut refused, 0.99) * 1e6,
        refusal_s
    );
    let heavy = samples
        .iter()
        .filter(|s| s.heavy && !s.refused && &s.client != good)
        .count();
    format!("queue {queue}  handler {handle}  reply {reply} us (p50/p99); others: {heavy} heavy served, {refusals} refused in the callback ({refusal})")
}

/// The hostile client's flood: one task per session in `theirs`, each with one request
/// in flight (a refused one sent again after `pause_ms`), until `stop`; each task returns
/// its applied and refused requests. `seqs` keeps the sessions' sequence numbers.
fn flood(
    c: Arc<Client>,
    theirs: &[SessionId],
    seqs: Arc<std::sync::Mutex<Vec<u64>>>,
    stop: Arc<AtomicBool>,
    flood_steps: bool,
    pause_ms: u64,
) -> tokio::task::JoinSet<(usize, usize)> {
    let mut set = tokio::task::JoinSet::new();
    for (k, &s) in theirs.iter().enumerate() {
        let (c, stop, seqs) = (c.clone(), stop.clone(), seqs.clone());
        set.spawn(async move {
            let mut seq = seqs.lock().unwrap()[k];
            let mut id = ((k as u64) << 40) | (seq << 8);
            let (mut applied, mut refused) = (0usize, 0usize);
            while !stop.load(Ordering::Relaxed) {
                id += 1;
                let reset = RequestBody::Reset {
                    session: s,
                    seq,
                    seed: None,
                    scenario_json: None,
                };
                let body = if flood_steps {
                    RequestBody::Step {
                        session: s,
                        seq,
                        action: vec![0.0; 3],
                    }
                } else {
                    reset.clone()
                };
                let Ok(reply) = c.request_bytes(encode(&Request::new(id, body))).await else {
                    continue;
                };
                match decode_response(&reply).map(|r| r.body) {
                    Ok(ResponseBody::Reset(_) | ResponseBody::Step(_)) => {
                        seq += 1;
                        applied += 1;
                    }
                    Ok(ResponseBody::Error(e)) if e.kind == ErrorKind::SequenceMismatch => {
                        seq = e.expected_seq.unwrap_or(seq);
                    }
                    // A step flood resets its episode when it ends.
                    Ok(ResponseBody::Error(e)) if e.kind == ErrorKind::EpisodeOver => {
                        if c.request_bytes(encode(&Request::new(id, reset)))
                            .await
                            .is_ok()
                        {
                            seq += 1;
                        }
                    }
                    _ => {
                        refused += 1;
                        tokio::time::sleep(Duration::from_millis(pause_ms)).await;
                    }
                }
            }
            seqs.lock().unwrap()[k] = seq;
            (applied, refused)
        });
    }
    set
}

/// The hostile client connected to `net`: takes its whole session quota (one more is
/// refused); returns it with its first 128 sessions.
async fn hostile_client(net: &NetConfig, quota: usize) -> (Client, Vec<SessionId>) {
    let mut hostile = Client::connect(net, "fair", Duration::from_secs(30))
        .await
        .unwrap();
    let mut theirs = Vec::new();
    for k in 0..quota as u64 {
        theirs.push(create(&mut hostile, ActionMode::Residual, k).await.unwrap());
    }
    let e = create(&mut hostile, ActionMode::Residual, 9)
        .await
        .unwrap_err();
    assert_eq!(e.kind, ErrorKind::QuotaExceeded);
    (hostile, theirs)
}

/// `fair_p99 --hostile ENDPOINT QUOTA step|reset PAUSE_MS`: the hostile client as a process
/// of its own: takes its quota, prints `ready`, floods until its stdin closes, then closes
/// its sessions and prints `applied refused`.
async fn hostile_process(args: &[String]) {
    let net = NetConfig {
        connect: vec![args[0].clone()],
        ..Default::default()
    };
    let quota: usize = args[1].parse().expect("quota");
    let (mut c, theirs) = hostile_client(&net, quota).await;
    println!("ready");
    let seqs = Arc::new(std::sync::Mutex::new(vec![0u64; 128]));
    let stop = Arc::new(AtomicBool::new(false));
    let cc = Arc::new(c);
    let mut set = flood(
        cc.clone(),
        &theirs[..128],
        seqs,
        stop.clone(),
        args[2] == "step",
        args[3].parse().expect("pause_ms"),
    );
    tokio::task::spawn_blocking(|| {
        let mut sink = String::new();
        let _ = std::io::Read::read_to_string(&mut std::io::stdin(), &mut sink);
    })
    .await
    .unwrap();
    stop.store(true, Ordering::Relaxed);
    let (mut applied, mut refused) = (0, 0);
    while let Some(r) = set.join_next().await {
        let (a, f) = r.unwrap();
        applied += a;
        refused += f;
    }
    c = Arc::try_unwrap(cc).ok().expect("the flood is over");
    for s in theirs {
        let _ = c.request(RequestBody::Close { session: s }).await;
    }
    println!("{applied} {refused}");
    c.close().await.unwrap();
}

#[tokio::main(flavor = "multi_thread")]
async fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().is_some_and(|a| a == "--hostile") {
        return hostile_process(&args[1..]).await;
    }
    let rounds: usize = args.first().map_or(5, |a| a.parse().expect("rounds"));
    let n: usize = args.get(1).map_or(2000, |a| a.parse().expect("steps"));
    let flood_steps = args.get(2).is_some_and(|a| a == "step");
    let pause_ms: u64 = args.get(3).map_or(10, |a| a.parse().expect("pause_ms"));
    // `process`: the hostile client in a process of its own (a round each), not in this one.
    let own_process = args.get(4).is_some_and(|a| a == "process");
    // `compare`: every other round with the scheduling classes before `sched` (a setting
    // the server leaves only with CAP_SYS_NICE).
    let compare = args.get(5).is_some_and(|a| a == "compare");
    let limits = Limits::default();
    let quota = limits.max_sessions_per_client;
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let cfg = ServeConfig {
        server_id: "fair".into(),
        net: NetConfig {
            listen: vec![ep.clone()],
            ..Default::default()
        },
        limits,
        baseline: Default::default(),
    };
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(run(cfg, async move {
        let _ = rx.await;
    }));
    let net = NetConfig {
        connect: vec![ep.clone()],
        ..Default::default()
    };
    let mut good = Client::connect(&net, "fair", Duration::from_secs(30))
        .await
        .unwrap();
    while good.request(RequestBody::Spec).await.is_err() {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let good_id = excavator_server::ClientId::from_bytes(good.name().as_bytes());
    let in_process = if own_process {
        None
    } else {
        let (c, theirs) = hostile_client(&net, quota).await;
        Some((Arc::new(c), theirs))
    };
    let session = create(&mut good, ActionMode::Direct, 0).await.unwrap();
    let mut seq = 0u64;
    steps(&mut good, session, &mut seq, 500).await; // warm-up
    println!(
        "two clients over loopback zenoh, {} cores, the hostile one {}; {rounds} rounds of {n} steps idle then beside a client at its quota of {quota} sessions with 128 {} in flight (refused ones sent again after {pause_ms} ms)",
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        if own_process { "in a process of its own" } else { "in this process" },
        if flood_steps { "steps" } else { "resets" },
    );
    let mut ratios = Vec::new();
    let seqs = Arc::new(std::sync::Mutex::new(vec![0u64; 128]));
    let (mut all_resets, mut all_refused) = (0, 0);
    let mut by_classes: Vec<(sched::Classes, Vec<f64>)> = Vec::new();
    for round in 0..rounds {
        // `compare`: odd rounds with the setting before (heavy workers at nice 10, default
        // slices), even ones as served.
        let classes = if compare && round % 2 == 1 {
            sched::Classes::Plain
        } else {
            sched::Classes::Split
        };
        if compare {
            sched::apply(classes);
        }
        profile::enable(true);
        let (c0, t0, m0, w0) = (
            cpu_by_thread(),
            Instant::now(),
            machine_busy(),
            waits_by_thread(),
        );
        let (mut idle, _, _) = steps(&mut good, session, &mut seq, n).await;
        let wall = t0.elapsed().as_secs_f64();
        let idle_waits = waits_between(&w0, &waits_by_thread());
        let idle_cpu = cpu_used(&c0, &cpu_by_thread(), wall);
        let idle_machine = (machine_busy() - m0) / wall;
        let idle_profile = server_side(&good_id);
        let stop = Arc::new(AtomicBool::new(false));
        let (mut set, mut child) = (None, None);
        if let Some((c, theirs)) = &in_process {
            set = Some(flood(
                c.clone(),
                &theirs[..128],
                seqs.clone(),
                stop.clone(),
                flood_steps,
                pause_ms,
            ));
        } else {
            use std::io::BufRead;
            let mut ch = std::process::Command::new(std::env::current_exe().unwrap())
                .args([
                    "--hostile",
                    &ep,
                    &quota.to_string(),
                    if flood_steps { "step" } else { "reset" },
                    &pause_ms.to_string(),
                ])
                .stdin(std::process::Stdio::piped())
                .stdout(std::process::Stdio::piped())
                .spawn()
                .unwrap();
            let mut out = std::io::BufReader::new(ch.stdout.take().unwrap());
            let mut line = String::new();
            out.read_line(&mut line).unwrap();
            assert_eq!(line.trim(), "ready");
            child = Some((ch, out));
        }
        tokio::time::sleep(Duration::from_millis(300)).await;
        profile::enable(true);
        let child_pid = child.as_ref().map(|(ch, _)| ch.id());
        let h0 = child_pid.map_or(0.0, cpu_of);
        let (c0, t0, m0, w0) = (
            cpu_by_thread(),
            Instant::now(),
            machine_busy(),
            waits_by_thread(),
        );
        let (mut loaded, resets, refused) = steps(&mut good, session, &mut seq, n).await;
        let wall = t0.elapsed().as_secs_f64();
        let loaded_waits = waits_between(&w0, &waits_by_thread());
        let loaded_cpu = cpu_used(&c0, &cpu_by_thread(), wall);
        let loaded_machine = (machine_busy() - m0) / wall;
        let hostile_cpu = child_pid.map_or(0.0, |p| (cpu_of(p) - h0) / wall);
        let loaded_profile = server_side(&good_id);
        stop.store(true, Ordering::Relaxed);
        let (mut applied, mut flood_refused) = (0, 0);
        if let Some(mut set) = set {
            while let Some(r) = set.join_next().await {
                let (a, f) = r.unwrap();
                applied += a;
                flood_refused += f;
            }
        }
        if let Some((mut ch, mut out)) = child {
            use std::io::BufRead;
            drop(ch.stdin.take());
            let mut line = String::new();
            out.read_line(&mut line).unwrap();
            let v: Vec<usize> = line
                .split_whitespace()
                .map(|x| x.parse().unwrap())
                .collect();
            (applied, flood_refused) = (v[0], v[1]);
            ch.wait().unwrap();
        }
        profile::enable(false);
        all_resets += resets;
        all_refused += refused;
        let (i50, i99) = (quantile(&mut idle, 0.5), quantile(&mut idle, 0.99));
        let (l50, l99) = (quantile(&mut loaded, 0.5), quantile(&mut loaded, 0.99));
        ratios.push(l99 / i99);
        if let Some(c) = by_classes.iter_mut().find(|c| c.0 == classes) {
            c.1.push(l99 / i99);
        } else {
            by_classes.push((classes, vec![l99 / i99]));
        }
        println!(
            "round {round}{}: idle p50 {:.0} us p99 {:.0} us | loaded p50 {:.0} us p99 {:.0} us = {:.2}x idle p99 | good resets {resets}, refused {refused} | hostile: {applied} applied, {flood_refused} refused",
            if compare { format!(" ({classes:?})") } else { String::new() },
            i50 * 1e6,
            i99 * 1e6,
            l50 * 1e6,
            l99 * 1e6,
            l99 / i99
        );
        println!("  idle   server side: {idle_profile}");
        println!("  loaded server side: {loaded_profile}");
        println!("  idle   run-queue wait per run, us: {idle_waits}");
        println!("  loaded run-queue wait per run, us: {loaded_waits}");
        println!(
            "  idle   CPU of this process: {idle_cpu}; whole machine busy {idle_machine:.2} cores"
        );
        println!("  loaded CPU of this process: {loaded_cpu}; hostile process {hostile_cpu:.2} cores; whole machine busy {loaded_machine:.2} cores");
    }
    let mut r = ratios.clone();
    println!(
        "loaded p99 / idle p99: min {:.2}x, median {:.2}x, max {:.2}x over {rounds} rounds; the good client's resets: {all_resets} sent, {all_refused} refused",
        quantile(&mut r, 0.0),
        quantile(&mut r, 0.5),
        quantile(&mut r, 1.0)
    );
    if compare {
        for (c, mut r) in by_classes {
            println!(
                "  {c:?}: min {:.2}x, median {:.2}x, max {:.2}x over {} rounds",
                quantile(&mut r, 0.0),
                quantile(&mut r, 0.5),
                quantile(&mut r, 1.0),
                r.len()
            );
        }
    }
    let _ = tx.send(());
    server.await.unwrap().unwrap();
}
