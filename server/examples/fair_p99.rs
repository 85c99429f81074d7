//! Issue 20's two-client figure, measured as paired phases and profiled: a good client's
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
//! The server and the good client run in this process; the hostile client runs here too
//! (its 128 tasks and its zenoh session share this process's runtimes, as in `excavator
//! bench serve`), or with `process` in a process of its own, or with `session` in a process
//! and a session (so an autogroup) of its own, as a client started from another shell.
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
        .attachment(c.name())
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

/// A good step: its request id, when it was sent, when its reply reached the client's
/// zenoh thread and when it reached the client's task.
type Timed = (u64, Instant, Instant, Instant);

/// Where the slowest 1 % of the good client's steps spent their time, against all of them
/// (medians, us): client to the server's callback, the queue, the handler, the reply's
/// send, the reply's way to the client's zenoh thread (the server's tx thread, loopback
/// TCP, the client's rx thread) and from there to the client's task.
fn breakdown(
    timed: &[Timed],
    samples: &[profile::Sample],
    good: &excavator_server::ClientId,
) -> String {
    let by_id: std::collections::HashMap<u64, &profile::Sample> = samples
        .iter()
        .filter(|s| &s.client == good && !s.refused)
        .map(|s| (s.id, s))
        .collect();
    let mut rows: Vec<[f64; 7]> = timed
        .iter()
        .filter_map(|(id, t0, at, t1)| {
            let s = by_id.get(id)?;
            let to = s.arrived.checked_duration_since(*t0)?.as_secs_f64();
            let rtt = (*t1 - *t0).as_secs_f64();
            let back = rtt - to - s.queue_s - s.handle_s - s.reply_s;
            let wake = (*t1 - *at).as_secs_f64();
            Some([rtt, to, s.queue_s, s.handle_s, s.reply_s, back - wake, wake])
        })
        .collect();
    rows.sort_by(|a, b| b[0].total_cmp(&a[0]));
    let med = |r: &[[f64; 7]], k: usize| {
        let mut v: Vec<f64> = r.iter().map(|x| x[k]).collect();
        quantile(&mut v, 0.5) * 1e6
    };
    let slow = &rows[..(rows.len() / 100).max(1).min(rows.len())];
    let f = |r: &[[f64; 7]]| {
        format!(
            "rtt {:.0}: to server {:.0}, queue {:.0}, handler {:.0}, reply {:.0}, back {:.0}, wake {:.0}",
            med(r, 0),
            med(r, 1),
            med(r, 2),
            med(r, 3),
            med(r, 4),
            med(r, 5),
            med(r, 6)
        )
    };
    format!("slowest 1 % {} | all {}", f(slow), f(&rows))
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

/// The whole machine's busy CPU time so far (all cores, everything but idle and iowait)
/// and the time the hypervisor ran something else on its cores (steal), s, from
/// `/proc/stat`.
fn machine() -> (f64, f64) {
    let Ok(stat) = std::fs::read_to_string("/proc/stat") else {
        return (0.0, 0.0);
    };
    let Some(line) = stat.lines().next() else {
        return (0.0, 0.0);
    };
    let v: Vec<f64> = line
        .split_whitespace()
        .skip(1)
        .filter_map(|x| x.parse().ok())
        .collect();
    let total: f64 = v.iter().take(8).sum();
    let idle = v.get(3).copied().unwrap_or(0.0) + v.get(4).copied().unwrap_or(0.0);
    let steal = v.get(7).copied().unwrap_or(0.0);
    ((total - idle - steal) / 100.0, steal / 100.0)
}

/// Adds the CPU used between two [`cpu_by_thread`] readings to `acc`, s by thread.
fn add_cpu(
    acc: &mut std::collections::BTreeMap<String, f64>,
    a: &std::collections::BTreeMap<String, f64>,
    b: &std::collections::BTreeMap<String, f64>,
) {
    for (k, x) in b {
        *acc.entry(k.clone()).or_insert(0.0) += x - a.get(k).copied().unwrap_or(0.0);
    }
}

/// CPU time by thread as cores (CPU s / `wall_s`), largest first.
fn cores(cpu: &std::collections::BTreeMap<String, f64>, wall_s: f64) -> String {
    let mut v: Vec<(&String, f64)> = cpu
        .iter()
        .map(|(k, x)| (k, x / wall_s))
        .filter(|(_, c)| *c >= 0.01)
        .collect();
    v.sort_by(|x, y| y.1.total_cmp(&x.1));
    let total: f64 = v.iter().map(|x| x.1).sum();
    let parts: Vec<String> = v.iter().map(|(k, c)| format!("{k} {c:.2}")).collect();
    format!("{total:.2} cores: {}", parts.join(", "))
}

/// What the server did for the others, from the profile: the heavy requests it served
/// and the refusals its zenoh callback sent (their time at p50 and p99 and in all).
fn others(good: &excavator_server::ClientId, samples: &[profile::Sample]) -> String {
    let mut refused: Vec<f64> = samples
        .iter()
        .filter(|s| s.refused)
        .map(|s| s.reply_s)
        .collect();
    let (n, all_s) = (refused.len(), refused.iter().sum::<f64>());
    let heavy = samples
        .iter()
        .filter(|s| s.heavy && !s.refused && &s.client != good)
        .count();
    format!(
        "{heavy} heavy served, {n} refused in the callback ({:.0}/{:.0} us at p50/p99, {all_s:.3} s in all)",
        quantile(&mut refused, 0.5) * 1e6,
        quantile(&mut refused, 0.99) * 1e6,
    )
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

/// A running flood: its tasks and their stop flag.
type Running = (tokio::task::JoinSet<(usize, usize)>, Arc<AtomicBool>);

/// The hostile client's flood, started and stopped between the good client's chunks.
struct Flood {
    c: Arc<Client>,
    theirs: Vec<SessionId>,
    seqs: Arc<std::sync::Mutex<Vec<u64>>>,
    steps: bool,
    pause_ms: u64,
    running: Option<Running>,
}

impl Flood {
    fn new(c: Client, theirs: Vec<SessionId>, steps: bool, pause_ms: u64) -> Self {
        Self {
            c: Arc::new(c),
            theirs,
            seqs: Arc::new(std::sync::Mutex::new(vec![0u64; 128])),
            steps,
            pause_ms,
            running: None,
        }
    }

    /// Starts 128 requests in flight.
    fn go(&mut self) {
        let stop = Arc::new(AtomicBool::new(false));
        let set = flood(
            self.c.clone(),
            &self.theirs[..128],
            self.seqs.clone(),
            stop.clone(),
            self.steps,
            self.pause_ms,
        );
        self.running = Some((set, stop));
    }

    /// Stops sending and waits for every request in flight to be answered: the requests
    /// applied and refused since [`Self::go`].
    async fn stop(&mut self) -> (usize, usize) {
        let (mut applied, mut refused) = (0, 0);
        if let Some((mut set, stop)) = self.running.take() {
            stop.store(true, Ordering::Relaxed);
            while let Some(r) = set.join_next().await {
                let (a, f) = r.unwrap();
                applied += a;
                refused += f;
            }
        }
        (applied, refused)
    }

    /// Closes the hostile client's sessions and its zenoh session.
    async fn end(mut self) {
        self.stop().await;
        let mut c = Arc::try_unwrap(self.c).ok().expect("the flood is over");
        for s in self.theirs {
            let _ = c.request(RequestBody::Close { session: s }).await;
        }
        c.close().await.unwrap();
    }
}

/// `fair_p99 --hostile ENDPOINT QUOTA step|reset PAUSE_MS`: the hostile client as a process
/// of its own: takes its quota and prints `ready`; then, line by line on its stdin, `go`
/// starts the flood and `stop` stops it and prints `applied refused`; at the end of its
/// stdin it closes its sessions.
async fn hostile_process(args: &[String]) {
    let net = NetConfig {
        connect: vec![args[0].clone()],
        config_file: std::env::var_os("FAIR_CLIENT_CONFIG").map(Into::into),
        ..Default::default()
    };
    let quota: usize = args[1].parse().expect("quota");
    let (c, theirs) = hostile_client(&net, quota).await;
    let mut f = Flood::new(
        c,
        theirs,
        args[2] == "step",
        args[3].parse().expect("pause_ms"),
    );
    println!("ready");
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel::<String>();
    std::thread::spawn(move || {
        for line in std::io::BufRead::lines(std::io::stdin().lock()) {
            if tx.send(line.unwrap_or_default()).is_err() {
                break;
            }
        }
    });
    while let Some(cmd) = rx.recv().await {
        match cmd.trim() {
            "go" => f.go(),
            "stop" => {
                let (a, r) = f.stop().await;
                println!("{a} {r}");
            }
            _ => {}
        }
    }
    f.end().await;
}

/// The hostile client, in this process or in a child process.
enum Hostile {
    Here(Flood),
    Child(
        std::process::Child,
        std::io::BufReader<std::process::ChildStdout>,
    ),
}

impl Hostile {
    /// A child process running [`hostile_process`] against `ep`, in a session of its own
    /// where `setsid` (so in an autogroup of its own, as a client started from another
    /// shell is).
    fn child(ep: &str, quota: usize, steps: bool, pause_ms: u64, setsid: bool) -> Self {
        use std::io::BufRead;
        let mut cmd = std::process::Command::new(std::env::current_exe().unwrap());
        if setsid {
            use std::os::unix::process::CommandExt;
            // SAFETY: setsid is async-signal-safe and touches nothing of the parent's.
            unsafe {
                cmd.pre_exec(|| {
                    libc::setsid();
                    Ok(())
                });
            }
        }
        let mut ch = cmd
            .args([
                "--hostile",
                ep,
                &quota.to_string(),
                if steps { "step" } else { "reset" },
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
        Self::Child(ch, out)
    }

    fn send(ch: &mut std::process::Child, line: &str) {
        use std::io::Write;
        let stdin = ch.stdin.as_mut().unwrap();
        stdin.write_all(line.as_bytes()).unwrap();
        stdin.flush().unwrap();
    }

    fn go(&mut self) {
        match self {
            Self::Here(f) => f.go(),
            Self::Child(ch, _) => Self::send(ch, "go\n"),
        }
    }

    async fn stop(&mut self) -> (usize, usize) {
        match self {
            Self::Here(f) => f.stop().await,
            Self::Child(ch, out) => {
                use std::io::BufRead;
                Self::send(ch, "stop\n");
                let mut line = String::new();
                out.read_line(&mut line).unwrap();
                let v: Vec<usize> = line
                    .split_whitespace()
                    .map(|x| x.parse().unwrap())
                    .collect();
                (v[0], v[1])
            }
        }
    }

    fn pid(&self) -> Option<u32> {
        match self {
            Self::Here(_) => None,
            Self::Child(ch, _) => Some(ch.id()),
        }
    }

    async fn end(self) {
        match self {
            Self::Here(f) => f.end().await,
            Self::Child(mut ch, _) => {
                drop(ch.stdin.take());
                ch.wait().unwrap();
            }
        }
    }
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
        hostile: Option<u32>,
    ) {
        profile::enable(true);
        let (c0, t0, m0, h0) = (
            cpu_by_thread(),
            Instant::now(),
            machine(),
            hostile.map_or(0.0, cpu_of),
        );
        let (rtts, resets, refused, timed) = steps(good, session, seq, n).await;
        self.wall_s += t0.elapsed().as_secs_f64();
        let m1 = machine();
        self.busy_s += m1.0 - m0.0;
        self.steal_s += m1.1 - m0.1;
        self.hostile_cpu_s += hostile.map_or(0.0, cpu_of) - h0;
        add_cpu(&mut self.cpu, &c0, &cpu_by_thread());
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

    fn report(&self, name: &str, good: &excavator_server::ClientId) {
        println!("  {name} others: {}", others(good, &self.samples));
        println!(
            "  {name} steps, us: {}",
            breakdown(&self.timed, &self.samples, good)
        );
        println!(
            "  {name} CPU of this process: {}; hostile process {:.2} cores; whole machine busy {:.2} cores, stolen {:.2}",
            cores(&self.cpu, self.wall_s),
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
    let limits = Limits::default();
    let quota = limits.max_sessions_per_client;
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let cfg = ServeConfig {
        server_id: "fair".into(),
        net: NetConfig {
            listen: vec![ep.clone()],
            config_file: std::env::var_os("FAIR_SERVER_CONFIG").map(Into::into),
            ..Default::default()
        },
        limits,
        baseline: Default::default(),
        heavy_cgroup: std::env::var_os("FAIR_HEAVY_CGROUP").map(Into::into),
    };
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(run(cfg, async move {
        let _ = rx.await;
    }));
    let net = NetConfig {
        connect: vec![ep.clone()],
        config_file: std::env::var_os("FAIR_CLIENT_CONFIG").map(Into::into),
        ..Default::default()
    };
    let mut good = Client::connect(&net, "fair", Duration::from_secs(30))
        .await
        .unwrap();
    while good.request(RequestBody::Spec).await.is_err() {
        assert!(!server.is_finished(), "{:?}", server.await.unwrap());
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let good_id = excavator_server::ClientId::from_bytes(good.name().as_bytes());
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
        "two clients over loopback zenoh, {} cores, the hostile one {}; {rounds} rounds of {n} steps idle and {n} beside a client at its quota of {quota} sessions with 128 {} in flight (refused ones sent again after {pause_ms} ms), alternated in {chunks} chunks of each",
        std::thread::available_parallelism().map_or(0, |n| n.get()),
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
            idle.chunk(&mut good, session, &mut seq, m, None).await;
            hostile.go();
            // The flood reaches its 128 in flight and the heavy queue fills.
            tokio::time::sleep(Duration::from_millis(200)).await;
            loaded
                .chunk(&mut good, session, &mut seq, m, hostile.pid())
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
        idle.report("idle  ", &good_id);
        loaded.report("loaded", &good_id);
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
    let _ = tx.send(());
    server.await.unwrap().unwrap();
}
