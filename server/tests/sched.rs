//! The scheduling classes of a running server's threads (`excavator_server::sched`), read
//! back from the kernel: heavy workers `SCHED_IDLE`, light workers and zenoh's runtime
//! threads at their nice with the 0.1 ms slice (where the kernel grants and shows slices).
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

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn heavy_workers_run_sched_idle_and_the_request_path_asks_for_the_short_slice() {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let cfg = ServeConfig {
        server_id: "sched".into(),
        net: NetConfig {
            listen: vec![endpoint.clone()],
            ..Default::default()
        },
        limits: Default::default(),
        baseline: Default::default(),
    };
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(run(cfg, async move {
        let _ = rx.await;
    }));
    let net = NetConfig {
        connect: vec![endpoint],
        ..Default::default()
    };
    let mut c = Client::connect(&net, "sched", Duration::from_secs(30))
        .await
        .unwrap();
    let mut answered = false;
    for _ in 0..200 {
        if c.request(RequestBody::Spec).await.is_ok() {
            answered = true;
            break;
        }
        tokio::time::sleep(Duration::from_millis(25)).await;
    }
    assert!(answered, "the server did not answer");
    // A create and a step: both pools and zenoh's runtimes have run.
    let created = c
        .request(RequestBody::CreateSession {
            scenario_json: String::new(),
            mode: ActionMode::Direct,
            seed: 1,
        })
        .await
        .unwrap();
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
    c.close().await.unwrap();
    let _ = tx.send(());
    server.await.unwrap().unwrap();
}
