//! The scheduling classes of a running server's threads (`excavator_server::sched`), read
//! back from the kernel: heavy workers `SCHED_IDLE`, light workers and zenoh's runtime
//! threads at their nice with the 0.1 ms slice (where the kernel grants and shows slices);
//! with `heavy_cgroup`, the heavy workers alone in that cgroup, made idle.
//! What the classes buy is measured, not asserted: `examples/fair_p99.rs`.
#![cfg(target_os = "linux")]

use excavator_protocol::*;
use excavator_server::sched::{LATENCY_SLICE_NS, ZENOH_THREAD_PREFIXES};
use excavator_server::{run, Client, NetConfig, ServeConfig};
use std::time::Duration;

/// A thread of this process: name, policy and nice (proc(5) fields 41 and 19), and its
/// slice, ns, where the kernel shows it (`sched`, with scheduler debugging).
struct Thread {
    name: String,
    policy: i64,
    nice: i64,
    slice_ns: Option<u64>,
}

fn threads() -> Vec<Thread> {
    let mut out = Vec::new();
    for t in std::fs::read_dir("/proc/self/task").unwrap().flatten() {
        let (Ok(name), Ok(stat)) = (
            std::fs::read_to_string(t.path().join("comm")),
            std::fs::read_to_string(t.path().join("stat")),
        ) else {
            continue; // the thread ended meanwhile
        };
        let f: Vec<i64> = stat[stat.rfind(')').unwrap() + 2..]
            .split(' ')
            .map(|x| x.trim().parse().unwrap_or(-1))
            .collect();
        let slice_ns = std::fs::read_to_string(t.path().join("sched"))
            .ok()
            .and_then(|s| {
                let line = s.lines().find(|l| l.starts_with("se.slice"))?.to_string();
                line.split(':').nth(1)?.trim().parse().ok()
            });
        out.push(Thread {
            name: name.trim().to_string(),
            policy: f[41 - 3],
            nice: f[19 - 3],
            slice_ns,
        });
    }
    out
}

/// Whether the kernel grants custom slices (Linux 6.12 and later).
fn custom_slices() -> bool {
    let r = std::fs::read_to_string("/proc/sys/kernel/osrelease").unwrap_or_default();
    let mut v = r
        .split(|c: char| !c.is_ascii_digit())
        .map(|x| x.parse::<u32>().unwrap_or(0));
    (v.next().unwrap_or(0), v.next().unwrap_or(0)) >= (6, 12)
}

/// A free loopback endpoint.
fn endpoint() -> String {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    format!("tcp/127.0.0.1:{port}")
}

/// A server `sched` listening on `endpoint`, its heavy workers in `heavy_cgroup`.
fn config(endpoint: &str, heavy_cgroup: Option<std::path::PathBuf>) -> ServeConfig {
    ServeConfig {
        server_id: "sched".into(),
        net: NetConfig {
            listen: vec![endpoint.to_string()],
            ..Default::default()
        },
        limits: Default::default(),
        baseline: Default::default(),
        heavy_cgroup,
    }
}

/// A client of the server on `endpoint`, once the server answers.
async fn client(endpoint: &str) -> Client {
    let net = NetConfig {
        connect: vec![endpoint.to_string()],
        ..Default::default()
    };
    let mut c = Client::connect(&net, "sched", Duration::from_secs(30))
        .await
        .unwrap();
    for _ in 0..200 {
        if c.request(RequestBody::Spec).await.is_ok() {
            return c;
        }
        tokio::time::sleep(Duration::from_millis(25)).await;
    }
    panic!("the server did not answer");
}

/// A running server, its heavy workers in `heavy_cgroup`.
struct Serving {
    stop: tokio::sync::oneshot::Sender<()>,
    task: tokio::task::JoinHandle<Result<(), String>>,
}

impl Serving {
    /// A server on a free loopback port and a client of it that has created one
    /// direct-mode session (so the heavy pool has run): the server, the client and the
    /// create's reply.
    async fn start(heavy_cgroup: Option<std::path::PathBuf>) -> (Self, Client, Response) {
        let endpoint = endpoint();
        let (stop, rx) = tokio::sync::oneshot::channel::<()>();
        let task = tokio::spawn(run(config(&endpoint, heavy_cgroup), async move {
            let _ = rx.await;
        }));
        let mut c = client(&endpoint).await;
        let created = c
            .request(RequestBody::CreateSession {
                scenario_json: String::new(),
                mode: ActionMode::Direct,
                seed: 1,
            })
            .await
            .unwrap();
        (Self { stop, task }, c, created)
    }

    /// Closes `c` and stops the server, which must end cleanly.
    async fn stop(self, c: Client) {
        c.close().await.unwrap();
        let _ = self.stop.send(());
        self.task.await.unwrap().unwrap();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn heavy_workers_run_sched_idle_and_the_request_path_asks_for_the_short_slice() {
    // A create and a step: both pools and zenoh's runtimes have run.
    let (server, mut c, created) = Serving::start(None).await;
    let ResponseBody::Created { session, .. } = created.body else {
        panic!("{created:?}");
    };
    let step = RequestBody::Step {
        session,
        seq: 0,
        action: vec![0.0; 3],
    };
    assert!(matches!(
        c.request(step).await.unwrap().body,
        ResponseBody::Step(_)
    ));
    // The transport sets zenoh's threads started since its last tick once a second.
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let all = threads();
    let slices = custom_slices() && all.iter().any(|t| t.slice_ns.is_some());
    let heavy: Vec<_> = all
        .iter()
        .filter(|t| t.name.starts_with("excavator-heavy"))
        .collect();
    let light: Vec<_> = all
        .iter()
        .filter(|t| t.name.starts_with("excavator-light"))
        .collect();
    let zenoh: Vec<_> = all
        .iter()
        .filter(|t| ZENOH_THREAD_PREFIXES.iter().any(|p| t.name.starts_with(p)))
        .collect();
    assert!(heavy.len() >= 2 && light.len() >= 2, "two pools of workers");
    // zenoh names its runtime threads `rx-0`, `tx-0`, ...: if it stops doing so, the
    // transport no longer finds them, and this fails.
    assert!(
        zenoh.iter().any(|t| t.name.starts_with("rx-"))
            && zenoh.iter().any(|t| t.name.starts_with("tx-")),
        "zenoh's reception and transmission threads by name: {:?}",
        all.iter().map(|t| &t.name).collect::<Vec<_>>()
    );
    for t in &heavy {
        assert_eq!(t.policy, libc::SCHED_IDLE as i64, "{}", t.name);
    }
    for t in light.iter().chain(&zenoh) {
        assert_eq!(t.policy, libc::SCHED_OTHER as i64, "{}", t.name);
        assert_eq!(t.nice, 0, "{}", t.name);
        if slices {
            assert_eq!(t.slice_ns, Some(LATENCY_SLICE_NS), "{}", t.name);
        }
    }
    // The test's own threads keep the default slice: only the server's are set.
    if slices {
        let main = all.iter().find(|t| t.name.starts_with("tokio-rt-worker"));
        assert_ne!(main.and_then(|t| t.slice_ns), Some(LATENCY_SLICE_NS));
    }
    server.stop(c).await;
}

/// A `heavy_cgroup` that is no cgroup: the server does not start, says why, and writes
/// nothing into the directory.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_heavy_cgroup_that_is_no_cgroup_stops_the_server_at_start() {
    let dir = std::env::temp_dir().join(format!("excavator-no-cgroup-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let serving = run(
        config(&endpoint(), Some(dir.clone())),
        std::future::pending(),
    );
    let e = tokio::time::timeout(Duration::from_secs(30), serving)
        .await
        .expect("run returns at start")
        .unwrap_err();
    assert!(
        e.contains(&format!("{} is not a cgroup", dir.display())),
        "{e}"
    );
    assert_eq!(
        std::fs::read_dir(&dir).unwrap().count(),
        0,
        "nothing written"
    );
    std::fs::remove_dir(&dir).unwrap();
}

/// A cgroup of the cgroup-v1 `cpu` hierarchy below this process's own, made for the test,
/// where the test may make one (a v1 `cpu` hierarchy mounted, and root or a delegated
/// cgroup); else why not. As root with the hierarchy mounted, failing to make it fails.
fn test_cgroup() -> Result<std::path::PathBuf, String> {
    let mounts = std::fs::read_to_string("/proc/self/mountinfo").map_err(|e| e.to_string())?;
    // mountinfo: ... mount point (field 5) ... " - " fstype source super-options.
    let mount = mounts
        .lines()
        .find_map(|l| {
            let (pre, post) = l.split_once(" - ")?;
            let mut post = post.split(' ');
            let (fstype, _, opts) = (post.next()?, post.next()?, post.next()?);
            (fstype == "cgroup" && opts.split(',').any(|o| o == "cpu"))
                .then(|| pre.split(' ').nth(4).map(str::to_string))?
        })
        .ok_or("no cgroup-v1 cpu hierarchy mounted")?;
    let own = std::fs::read_to_string("/proc/self/cgroup")
        .map_err(|e| e.to_string())?
        .lines()
        .find_map(|l| {
            let mut f = l.splitn(3, ':');
            let (_, ctrls, path) = (f.next()?, f.next()?, f.next()?);
            ctrls
                .split(',')
                .any(|c| c == "cpu")
                .then(|| path.to_string())
        })
        .ok_or("this process is in no cpu cgroup")?;
    let dir = std::path::Path::new(&mount)
        .join(own.trim_start_matches('/'))
        .join(format!("excavator-heavy-test-{}", std::process::id()));
    match std::fs::create_dir(&dir) {
        Ok(()) => Ok(dir),
        // As root with the hierarchy mounted the test must run, not skip.
        // SAFETY: geteuid has no arguments and cannot fail.
        Err(e) if unsafe { libc::geteuid() } == 0 => panic!("mkdir {}: {e}", dir.display()),
        Err(e) => Err(format!("mkdir {}: {e}", dir.display())),
    }
}

/// With `heavy_cgroup`, every heavy worker runs in that cgroup, which is idle, and it
/// still serves heavy requests; the light workers and zenoh's threads stay out of it.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn heavy_workers_join_an_idle_cgroup() {
    let dir = match test_cgroup() {
        Ok(d) => d,
        Err(why) => {
            eprintln!("skipped: cannot make a cpu cgroup here ({why})");
            return;
        }
    };
    /// Removes the test's cgroup however the test ends (once its threads have gone).
    struct Remove(std::path::PathBuf);
    impl Drop for Remove {
        fn drop(&mut self) {
            for _ in 0..100 {
                if std::fs::remove_dir(&self.0).is_ok() {
                    return;
                }
                std::thread::sleep(Duration::from_millis(20));
            }
        }
    }
    let _remove = Remove(dir.clone());
    let (server, c, created) = Serving::start(Some(dir.clone())).await;
    assert!(
        matches!(created.body, ResponseBody::Created { .. }),
        "{created:?}"
    );
    let tids: Vec<String> = std::fs::read_to_string(dir.join("tasks"))
        .unwrap()
        .lines()
        .map(str::to_string)
        .collect();
    let names: Vec<String> = tids
        .iter()
        .map(|t| std::fs::read_to_string(format!("/proc/self/task/{t}/comm")).unwrap_or_default())
        .map(|n| n.trim().to_string())
        .collect();
    let workers = std::thread::available_parallelism()
        .map_or(2, |n| n.get())
        .max(2);
    // This test's server's heavy workers, and no thread of another kind.
    assert_eq!(names.len(), workers, "{names:?}");
    assert!(
        names.iter().all(|n| n.starts_with("excavator-heavy")),
        "{names:?}"
    );
    assert_eq!(
        std::fs::read_to_string(dir.join("cpu.idle"))
            .unwrap()
            .trim(),
        "1"
    );
    server.stop(c).await;
    // The workers have ended: the cgroup is empty and goes.
    std::fs::remove_dir(&dir).unwrap();
    std::mem::forget(_remove);
}
