//! The two-client fair-share figure, measured as paired phases and profiled: a good client's
//! step round trips with the server otherwise idle, and beside a hostile client that holds
//! its session quota and keeps 128 requests in flight (each sent again as soon as it is
//! answered; a refused one after a pause of `pause_ms`), over loopback zenoh. Each of the
//! `rounds` rounds alternates idle and loaded chunks (`FAIR_CHUNKS`, default 4, of
//! `steps / chunks` steps each; the hostile client keeps its sessions throughout and floods
//! only in the loaded chunks), so that both phases meet the same machine: on a shared
//! virtual machine the idle p99 alone moves severalfold from one second to the next with
//! what the hypervisor runs beside it (the `stolen` figure).
//!
//! For each phase it prints the step RTT p50 and p99; where the slowest 1 % of the good
//! client's steps spent their time: to the server's callback, the queue, the handler and
//! the reply's send ([`excavator_server::profile`]), the reply's way to the client's zenoh
//! thread and from there to its task; the server process's CPU by thread, the hostile
//! process's, the whole machine's and the CPU time stolen by the hypervisor; and the good
//! client's resets (one per 20 steps) and how many were refused.
//!
//! The good client runs in this process, and so does the server unless `FAIR_SERVER` is
//! `process` (a process of its own) or `session` (a process and a session of its own, as
//! `excavator serve` started from another shell; there is no breakdown then, the profile
//! being the server's). The hostile client runs here too (its 128 tasks and its zenoh
//! session share this process's runtimes, as in `excavator bench serve`), or with
//! `process` in a process of its own, or with `session` in a process and a session (so an
//! autogroup) of its own, as a client started from another shell. `FAIR_HEAVY_CGROUP`
//! names a cpu cgroup for the server's heavy workers (`ServeConfig::heavy_cgroup`).
//! `FAIR_SERVER_CONFIG` and `FAIR_CLIENT_CONFIG` name zenoh configuration files for the
//! server and the clients (experiments with zenoh's own settings).
//!
//! With `compare`, the odd rounds run with the scheduling classes before
//! [`excavator_server::sched`] (heavy workers at nice 10, default slices; leaving
//! `SCHED_IDLE` needs `CAP_SYS_NICE`) and the summary gives each setting's ratios.
//!
//! `cargo run --release -p excavator-server --example fair_p99 -- [rounds] [steps]
//! [flood: reset|step] [pause_ms] [here|process|session] [compare]` (defaults 5, 2000,
//! reset, 10, here, no comparison).

mod hostile;
mod measure;

use excavator_protocol::*;
use excavator_server::{profile, run, sched, Client, Limits, NetConfig, ServeConfig};
use hostile::{create, hostile_client, hostile_process, spawn_self, Flood, Hostile};
use measure::*;
use std::time::{Duration, Instant};

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// `n` steps of `session` one after another (a reset every 20 steps and where the episode
/// ends): the step RTTs, s, and the resets sent and refused.
async fn steps(
    c: &mut Client,
    session: SessionId,
    seq: &mut u64,
    n: usize,
) -> (Vec<f64>, usize, usize, Vec<Timed>) {
    let (mut rtts, mut resets, mut refused) = (Vec::with_capacity(n), 0, 0);
    let mut timed = Vec::with_capacity(n);
    for k in 0..n {
        let action = vec![0.3 * ((k as f64) * 0.1).sin(), 0.2, -0.1];
        let (r, t0, arrived) = step_timed(c, k as u64, session, *seq, action).await;
        rtts.push(t0.elapsed().as_secs_f64());
        timed.push((r.id, t0, arrived, Instant::now()));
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
    (rtts, resets, refused, timed)
}

/// One step of the good client, sent as `Client::request` sends it but with a callback
/// that notes when the reply reached the client's zenoh thread: the reply, when the step
/// was sent and when its reply arrived.
async fn step_timed(
    c: &Client,
    k: u64,
    session: SessionId,
    seq: u64,
    action: Vec<f64>,
) -> (Response, Instant, Instant) {
    let id = (1 << 40) | (seq << 16) | (k & 0xffff);
    let bytes = encode(&Request::new(
        id,
        RequestBody::Step {
            session,
            seq,
            action,
        },
    ));
    let (tx, rx) = tokio::sync::oneshot::channel::<(Vec<u8>, Instant)>();
    let tx = std::sync::Mutex::new(Some(tx));
    let t0 = Instant::now();
    c.zenoh_session()
        .get(excavator_server::transport::rpc_key("fair"))
        .payload(bytes)
        .attachment(c.attachment().to_string())
        .callback(move |reply| {
            let at = Instant::now();
            if let (Ok(s), Some(tx)) = (reply.result(), tx.lock().unwrap().take()) {
                let _ = tx.send((s.payload().to_bytes().into_owned(), at));
            }
        })
        .await
        .unwrap();
    let (reply, arrived) = rx.await.expect("a reply");
    let r = decode_response(&reply).unwrap();
    assert_eq!(r.id, id);
    (r, t0, arrived)
}

/// The server: id `fair` on `ep`, with `FAIR_SERVER_CONFIG`'s zenoh configuration and its
/// heavy workers in `FAIR_HEAVY_CGROUP` where set.
fn server_config(ep: &str) -> ServeConfig {
    ServeConfig {
        server_id: "fair".into(),
        net: NetConfig {
            listen: vec![ep.to_string()],
            config_file: std::env::var_os("FAIR_SERVER_CONFIG").map(Into::into),
            ..Default::default()
        },
        limits: Limits::default(),
        baseline: Default::default(),
        heavy_cgroup: std::env::var_os("FAIR_HEAVY_CGROUP").map(Into::into),
    }
}

/// A client on `ep`, with `FAIR_CLIENT_CONFIG`'s zenoh configuration, once the server
/// answers (`server`: the server's task where it runs here, to report why it stopped).
async fn client(ep: &str, server: Option<&tokio::task::JoinHandle<Result<(), String>>>) -> Client {
    let net = NetConfig {
        connect: vec![ep.to_string()],
        config_file: std::env::var_os("FAIR_CLIENT_CONFIG").map(Into::into),
        ..Default::default()
    };
    let mut c = Client::connect(&net, "fair", Duration::from_secs(30))
        .await
        .unwrap();
    while c.request(RequestBody::Spec).await.is_err() {
        assert!(
            !server.is_some_and(|s| s.is_finished()),
            "the server stopped"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    c
}

/// The server, in this process or in a child process.
enum Server {
    Here(
        tokio::task::JoinHandle<Result<(), String>>,
        tokio::sync::oneshot::Sender<()>,
    ),
    Child(std::process::Child),
}

impl Server {
    /// The server on `ep`: here, or with `FAIR_SERVER` `process` (or `session`) in a
    /// process (and a session) of its own.
    fn start(ep: &str, child: Option<&str>) -> Self {
        match child {
            Some(m) => Self::Child(spawn_self(&["--server", ep], m == "session").0),
            None => {
                let (tx, rx) = tokio::sync::oneshot::channel::<()>();
                let h = tokio::spawn(run(server_config(ep), async move {
                    let _ = rx.await;
                }));
                Self::Here(h, tx)
            }
        }
    }

    fn pid(&self) -> Option<u32> {
        match self {
            Self::Here(..) => None,
            Self::Child(ch) => Some(ch.id()),
        }
    }

    async fn stop(self) {
        match self {
            Self::Here(h, tx) => {
                let _ = tx.send(());
                h.await.unwrap().unwrap();
            }
            Self::Child(mut ch) => {
                drop(ch.stdin.take());
                ch.wait().unwrap();
            }
        }
    }
}

/// `fair_p99 --server ENDPOINT`: the server as a process of its own; prints `ready` once
/// it answers and serves until its stdin ends.
async fn server_process(ep: &str) {
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(run(server_config(ep), async move {
        let _ = rx.await;
    }));
    client(ep, Some(&server)).await.close().await.unwrap();
    println!("ready");
    let _ = tokio::task::spawn_blocking(|| {
        std::io::Read::read_to_end(&mut std::io::stdin(), &mut Vec::new())
    })
    .await;
    let _ = tx.send(());
    server.await.unwrap().unwrap();
}

/// One phase (idle or loaded) of a round, over its chunks.
#[derive(Default)]
struct Phase {
    rtts: Vec<f64>,
    timed: Vec<Timed>,
    samples: Vec<profile::Sample>,
    cpu: std::collections::BTreeMap<String, f64>,
    wall_s: f64,
    busy_s: f64,
    steal_s: f64,
    hostile_cpu_s: f64,
    good_cpu_s: f64,
    resets: usize,
    refused: usize,
}

impl Phase {
    /// `n` steps of the good client, added to this phase.
    async fn chunk(
        &mut self,
        good: &mut Client,
        session: SessionId,
        seq: &mut u64,
        n: usize,
        (hostile, server): (Option<u32>, Option<u32>),
    ) {
        profile::enable(true);
        let me = std::process::id();
        let (c0, t0, m0, h0, g0) = (
            cpu_by_thread(server),
            Instant::now(),
            machine(),
            hostile.map_or(0.0, cpu_of),
            cpu_of(me),
        );
        let (rtts, resets, refused, timed) = steps(good, session, seq, n).await;
        self.wall_s += t0.elapsed().as_secs_f64();
        let m1 = machine();
        self.busy_s += m1.0 - m0.0;
        self.steal_s += m1.1 - m0.1;
        self.hostile_cpu_s += hostile.map_or(0.0, cpu_of) - h0;
        self.good_cpu_s += cpu_of(me) - g0;
        add_cpu(&mut self.cpu, &c0, &cpu_by_thread(server));
        self.samples.extend(profile::take());
        profile::enable(false);
        self.rtts.extend(rtts);
        self.timed.extend(timed);
        self.resets += resets;
        self.refused += refused;
    }

    /// The p50 and p99 step RTT, s.
    fn p50_p99(&self) -> (f64, f64) {
        let mut v = self.rtts.clone();
        (quantile(&mut v, 0.5), quantile(&mut v, 0.99))
    }

    fn report(&self, name: &str, good: &excavator_server::ClientId, server_here: bool) {
        if server_here {
            println!("  {name} others: {}", others(good, &self.samples));
            println!(
                "  {name} steps, us: {}",
                breakdown(&self.timed, &self.samples, good)
            );
        }
        println!(
            "  {name} CPU of the server's process: {}; {}hostile process {:.2} cores; whole machine busy {:.2} cores, stolen {:.2}",
            cores(&self.cpu, self.wall_s),
            if server_here { String::new() } else { format!("good client's process {:.2} cores; ", self.good_cpu_s / self.wall_s) },
            self.hostile_cpu_s / self.wall_s,
            self.busy_s / self.wall_s,
            self.steal_s / self.wall_s
        );
    }
}

#[tokio::main(flavor = "multi_thread")]
async fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().is_some_and(|a| a == "--hostile") {
        return hostile_process(&args[1..]).await;
    }
    if args.first().is_some_and(|a| a == "--server") {
        return server_process(&args[1]).await;
    }
    let arg = |k: usize| args.get(k).map(String::as_str);
    let rounds: usize = arg(0).map_or(5, |a| a.parse().expect("rounds"));
    let n: usize = arg(1).map_or(2000, |a| a.parse().expect("steps"));
    let flood_steps = arg(2) == Some("step");
    let pause_ms: u64 = arg(3).map_or(10, |a| a.parse().expect("pause_ms"));
    // `process`: the hostile client in a process of its own, in the server's session;
    // `session`: in a process and a session (autogroup) of its own; otherwise in this one.
    let own_process = matches!(arg(4), Some("process" | "session"));
    let setsid = arg(4) == Some("session");
    // `compare`: every other round with the scheduling classes before `sched` (a setting
    // the server leaves only with CAP_SYS_NICE).
    let compare = arg(5) == Some("compare");
    let chunks: usize = std::env::var("FAIR_CHUNKS").map_or(4, |c| c.parse().expect("chunks"));
    let quota = Limits::default().max_sessions_per_client;
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let server_child = std::env::var("FAIR_SERVER").ok();
    assert!(
        matches!(server_child.as_deref(), None | Some("process" | "session")),
        "FAIR_SERVER: process or session"
    );
    let server = Server::start(&ep, server_child.as_deref());
    let mut good = client(
        &ep,
        match &server {
            Server::Here(h, _) => Some(h),
            Server::Child(_) => None,
        },
    )
    .await;
    let net = NetConfig {
        connect: vec![ep.clone()],
        config_file: std::env::var_os("FAIR_CLIENT_CONFIG").map(Into::into),
        ..Default::default()
    };
    let good_id = good.client_id();
    let mut hostile = if own_process {
        Hostile::child(&ep, quota, flood_steps, pause_ms, setsid)
    } else {
        let (c, theirs) = hostile_client(&net, quota).await;
        Hostile::Here(Flood::new(c, theirs, flood_steps, pause_ms))
    };
    let session = create(&mut good, ActionMode::Direct, 0).await.unwrap();
    let mut seq = 0u64;
    let _ = steps(&mut good, session, &mut seq, 500).await; // warm-up
    println!(
        "two clients over loopback zenoh, {} cores, the server {}, the hostile client {}; {rounds} rounds of {n} steps idle and {n} beside a client at its quota of {quota} sessions with 128 {} in flight (refused ones sent again after {pause_ms} ms), alternated in {chunks} chunks of each",
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        match server_child.as_deref() {
            None => "in this process with the good client",
            Some("session") => "in a process and a session of its own",
            Some(_) => "in a process of its own",
        },
        match (own_process, setsid) {
            (false, _) => "in this process",
            (true, false) => "in a process of its own",
            (true, true) => "in a process and a session of its own",
        },
        if flood_steps { "steps" } else { "resets" },
    );
    let mut ratios = Vec::new();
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
        let (mut idle, mut loaded) = (Phase::default(), Phase::default());
        let (mut applied, mut flood_refused) = (0, 0);
        for k in 0..chunks {
            let m = n / chunks + usize::from(k < n % chunks);
            idle.chunk(&mut good, session, &mut seq, m, (None, server.pid()))
                .await;
            hostile.go();
            // The flood reaches its 128 in flight and the heavy queue fills.
            tokio::time::sleep(Duration::from_millis(200)).await;
            loaded
                .chunk(
                    &mut good,
                    session,
                    &mut seq,
                    m,
                    (hostile.pid(), server.pid()),
                )
                .await;
            let (a, r) = hostile.stop().await;
            applied += a;
            flood_refused += r;
        }
        all_resets += loaded.resets;
        all_refused += loaded.refused;
        let (i50, i99) = idle.p50_p99();
        let (l50, l99) = loaded.p50_p99();
        ratios.push(l99 / i99);
        if let Some(c) = by_classes.iter_mut().find(|c| c.0 == classes) {
            c.1.push(l99 / i99);
        } else {
            by_classes.push((classes, vec![l99 / i99]));
        }
        println!(
            "round {round}{}: idle p50 {:.0} us p99 {:.0} us | loaded p50 {:.0} us p99 {:.0} us = {:.2}x idle p99 | good resets {}, refused {} | hostile: {applied} applied, {flood_refused} refused",
            if compare { format!(" ({classes:?})") } else { String::new() },
            i50 * 1e6,
            i99 * 1e6,
            l50 * 1e6,
            l99 * 1e6,
            l99 / i99,
            loaded.resets,
            loaded.refused,
        );
        idle.report("idle  ", &good_id, server.pid().is_none());
        loaded.report("loaded", &good_id, server.pid().is_none());
    }
    let mut r = ratios.clone();
    println!(
        "loaded p99 / idle p99: min {:.2}x, median {:.2}x, max {:.2}x over {rounds} rounds; the good client's resets beside the flood: {all_resets} sent, {all_refused} refused",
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
    hostile.end().await;
    server.stop().await;
}
