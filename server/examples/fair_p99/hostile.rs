//! The hostile client of `fair_p99`: its quota of sessions and its flood of 128 requests in
//! flight, in the benchmark's process or in a child process.

use excavator_protocol::*;
use excavator_server::{Client, NetConfig};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

pub async fn create(c: &mut Client, mode: ActionMode, seed: u64) -> Result<SessionId, ErrorReply> {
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

/// The hostile client's flood: one task per session in `theirs`, each with one request
/// in flight (a refused one sent again after `pause_ms`), until `stop`; each task returns
/// its applied and refused requests. `seqs` keeps the sessions' sequence numbers.
pub fn flood(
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
pub async fn hostile_client(net: &NetConfig, quota: usize) -> (Client, Vec<SessionId>) {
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
pub type Running = (tokio::task::JoinSet<(usize, usize)>, Arc<AtomicBool>);

/// The hostile client's flood, started and stopped between the good client's chunks.
pub struct Flood {
    c: Arc<Client>,
    theirs: Vec<SessionId>,
    seqs: Arc<std::sync::Mutex<Vec<u64>>>,
    steps: bool,
    pause_ms: u64,
    running: Option<Running>,
}

impl Flood {
    pub fn new(c: Client, theirs: Vec<SessionId>, steps: bool, pause_ms: u64) -> Self {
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
    pub fn go(&mut self) {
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
    pub async fn stop(&mut self) -> (usize, usize) {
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
    pub async fn end(mut self) {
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
pub async fn hostile_process(args: &[String]) {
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

/// This program run again as a child process with `args`, in a session of its own where
/// `setsid` (so in an autogroup of its own, as a program started from another shell is),
/// once it has printed `ready`: the child, and its stdout.
pub fn spawn_self(
    args: &[&str],
    setsid: bool,
) -> (
    std::process::Child,
    std::io::BufReader<std::process::ChildStdout>,
) {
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
        .args(args)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut out = std::io::BufReader::new(ch.stdout.take().unwrap());
    let mut line = String::new();
    out.read_line(&mut line).unwrap();
    assert_eq!(line.trim(), "ready", "{args:?}");
    (ch, out)
}

/// The hostile client, in this process or in a child process.
pub enum Hostile {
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
    pub fn child(ep: &str, quota: usize, steps: bool, pause_ms: u64, setsid: bool) -> Self {
        let (q, p) = (quota.to_string(), pause_ms.to_string());
        let (ch, out) = spawn_self(
            &[
                "--hostile",
                ep,
                &q,
                if steps { "step" } else { "reset" },
                &p,
            ],
            setsid,
        );
        Self::Child(ch, out)
    }

    pub fn send(ch: &mut std::process::Child, line: &str) {
        use std::io::Write;
        let stdin = ch.stdin.as_mut().unwrap();
        stdin.write_all(line.as_bytes()).unwrap();
        stdin.flush().unwrap();
    }

    pub fn go(&mut self) {
        match self {
            Self::Here(f) => f.go(),
            Self::Child(ch, _) => Self::send(ch, "go\n"),
        }
    }

    pub async fn stop(&mut self) -> (usize, usize) {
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

    pub fn pid(&self) -> Option<u32> {
        match self {
            Self::Here(_) => None,
            Self::Child(ch, _) => Some(ch.id()),
        }
    }

    pub async fn end(self) {
        match self {
            Self::Here(f) => f.end().await,
            Self::Child(mut ch, _) => {
                drop(ch.stdin.take());
                ch.wait().unwrap();
            }
        }
    }
}
