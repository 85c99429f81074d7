//! How the kernel schedules the server's threads (Linux; elsewhere every call is a no-op).
//!
//! Two classes, so that a client's step never waits for a core that another client's
//! creates and resets are using:
//!
//! - **Heavy workers are `SCHED_IDLE`** ([`heavy_worker`]): they run on CPU time that no
//!   other thread of the server's scheduling group (its autogroup or cgroup) wants. Any
//!   other thread that wakes on their core preempts them at once, and the kernel places a
//!   waking thread on a core that runs only `SCHED_IDLE` threads as on an idle one. At
//!   nice 10 (before) a waking thread could wait behind a heavy worker's protected slice
//!   (1.4 ms on 2 cores) or until the next tick (4 ms at 250 Hz).
//! - **The request path asks for a short slice** ([`latency_thread`]): the light workers and
//!   zenoh's runtime threads (which read the links, run the queryable's callback and send
//!   the replies) ask for [`LATENCY_SLICE_NS`], so that on Linux 6.12 and later (EEVDF's
//!   custom slices) they preempt a thread with the default slice when they wake (a flood
//!   of another client's threads, say) instead of waiting for its slice to end. They run
//!   for microseconds at a time, so the short slice costs them nothing. Older kernels
//!   ignore the request.
//!
//! Neither needs a privilege. The price: a heavy request waits while another thread of the
//! same scheduling group keeps every core busy (a CPU-bound trainer started from the same
//! shell session as the server, say). Where that matters, give the server a group of its
//! own (a systemd unit, `setsid`); between groups the kernel shares the cores by group,
//! whatever the policy of the threads inside.
//!
//! That sharing by group is also the limit of `SCHED_IDLE`: the heavy workers' CPU time
//! is charged to the server's group, which they keep runnable on every core, so that a
//! busy group of another session (a flooding client started from another shell) is not
//! preempted when a request-path thread of the server wakes. Where the server may use a
//! cgroup (root, or one delegated to it), [`join_idle_cgroup`] puts the heavy workers in
//! an idle one of their own (`ServeConfig::heavy_cgroup`, `excavator serve
//! --heavy-cgroup`). Measured by `server/examples/fair_p99.rs` (docs/serve.md, "Fair
//! shares").

/// The slice that the request path's threads ask for, ns: 0.1 ms, the shortest that Linux
/// grants (`sched_setattr(2)`: a `SCHED_OTHER` thread's `sched_runtime`, clamped to
/// 0.1-100 ms; the default is 0.7 ms x (1 + log2 cores), 1.4 ms on 2 cores).
pub const LATENCY_SLICE_NS: u64 = 100_000;

/// The name prefixes of zenoh 1.10's runtime threads (`ZRuntime`: application, acceptor,
/// transmission, reception, network), which carry every query and reply.
pub const ZENOH_THREAD_PREFIXES: [&str; 5] = ["app-", "acc-", "tx-", "rx-", "net-"];

/// How the threads are scheduled: [`Classes::Split`] in service; [`Classes::Plain`] is the
/// setting before it (heavy workers at nice 10, every slice the default), kept so that
/// `examples/fair_p99.rs` can compare the two on the same machine, round by round.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Classes {
    /// Heavy workers `SCHED_IDLE`, the request path with [`LATENCY_SLICE_NS`].
    Split,
    /// Heavy workers at nice 10, default slices.
    Plain,
}

/// Puts the calling thread, a heavy worker, in the heavy class: `SCHED_IDLE` (at nice 10
/// where the kernel refuses it). The heavy batch pool's threads ([`crate::pool`]) put
/// themselves in the class too.
pub fn heavy_worker() {
    HEAVY.with(|h| h.set(true));
    set_heavy(0, Classes::Split);
}

thread_local! {
    /// Whether this thread is a heavy worker ([`heavy_worker`]).
    static HEAVY: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Whether the calling thread put itself in the heavy class ([`heavy_worker`]): a batch
/// it runs goes to the heavy pool ([`crate::pool`]).
pub fn is_heavy() -> bool {
    HEAVY.with(|h| h.get())
}

/// The filesystem magic numbers of cgroup v1 and v2 (`statfs(2)`).
const CGROUP_MAGICS: [i64; 2] = [0x0027_e0eb, 0x6367_7270];

/// Moves the calling thread, a heavy worker, into the cpu cgroup `dir` and makes that
/// cgroup idle (`cpu.idle` 1): its threads then run only on CPU time that no other group
/// wants, as `SCHED_IDLE` does inside a group, and their time is no longer charged to the
/// server's own group (its autogroup or cgroup).
///
/// Why: `SCHED_IDLE` ranks threads inside their group only. Between groups the kernel
/// shares the cores by group, so heavy workers that keep the server's group runnable on
/// every core leave it no credit: with a busy group of another session on the same cores
/// (a flooding client started from another shell), a waking request-path thread waits for
/// that group's slice to end. Measured by `examples/fair_p99.rs` (docs/serve.md, "Fair
/// shares").
///
/// `dir` must exist on a cgroup filesystem: in cgroup v1 a cgroup of the `cpu` hierarchy,
/// in v2 a threaded cgroup of the server's threaded domain (its thread is written to
/// `cgroup.threads`, in v1 to `tasks`). Setting it up takes root or a delegated cgroup
/// (docs/serve.md). Refused, with the reason, if `dir` is not a cgroup, its `cpu.idle`
/// does not read 1 once written, or the kernel does not take the thread; nothing is
/// written outside a cgroup.
pub fn join_idle_cgroup(dir: &std::path::Path) -> Result<(), String> {
    #[cfg(target_os = "linux")]
    {
        let name = dir.display();
        let c = std::ffi::CString::new(dir.as_os_str().as_encoded_bytes())
            .map_err(|_| format!("{name}: the path holds a NUL byte"))?;
        // SAFETY: statfs writes into `fs`, which lives across the call; `c` is a valid C
        // string.
        let magic = unsafe {
            let mut fs: libc::statfs = std::mem::zeroed();
            if libc::statfs(c.as_ptr(), &mut fs) != 0 {
                return Err(format!("{name}: {}", std::io::Error::last_os_error()));
            }
            fs.f_type as i64
        };
        if !CGROUP_MAGICS.contains(&magic) {
            return Err(format!(
                "{name} is not a cgroup (filesystem magic {magic:#x})"
            ));
        }
        let idle = dir.join("cpu.idle");
        std::fs::write(&idle, "1")
            .map_err(|e| format!("{}: {e} (a cgroup of the cpu controller?)", idle.display()))?;
        let now = std::fs::read_to_string(&idle).map_err(|e| format!("{}: {e}", idle.display()))?;
        if now.trim() != "1" {
            return Err(format!(
                "{} reads {} once set to 1",
                idle.display(),
                now.trim()
            ));
        }
        let threads = dir.join("cgroup.threads");
        let file = if threads.exists() {
            threads
        } else {
            dir.join("tasks")
        };
        // SAFETY: gettid has no arguments.
        let tid = unsafe { libc::syscall(libc::SYS_gettid) };
        std::fs::write(&file, tid.to_string())
            .map_err(|e| format!("{}: thread {tid} not taken: {e}", file.display()))
    }
    #[cfg(not(target_os = "linux"))]
    {
        Err(format!("{}: cgroups are Linux's", dir.display()))
    }
}

/// Puts the calling thread, a light worker, in the latency class ([`LATENCY_SLICE_NS`]).
pub fn latency_thread() {
    set_slice(0, LATENCY_SLICE_NS);
}

/// Puts zenoh's runtime threads of this process ([`ZENOH_THREAD_PREFIXES`]) in the latency
/// class; the transport calls it every second, since zenoh starts a runtime's threads when
/// it is first used. Returns how many threads it set.
pub fn zenoh_threads() -> usize {
    let mut n = 0;
    for (tid, name) in threads() {
        if ZENOH_THREAD_PREFIXES.iter().any(|p| name.starts_with(p))
            && set_slice(tid, LATENCY_SLICE_NS)
        {
            n += 1;
        }
    }
    n
}

/// Sets every worker and zenoh thread of this process to `classes` (the comparison of
/// `examples/fair_p99.rs`). Leaving `SCHED_IDLE` needs `CAP_SYS_NICE`; without it the heavy
/// workers stay in it. Returns how many threads it set.
pub fn apply(classes: Classes) -> usize {
    let slice = match classes {
        Classes::Split => LATENCY_SLICE_NS,
        Classes::Plain => 0,
    };
    let mut n = 0;
    for (tid, name) in threads() {
        let done = if name.starts_with("excavator-heavy") {
            set_heavy(tid, classes)
        } else if name.starts_with("excavator-light")
            || ZENOH_THREAD_PREFIXES.iter().any(|p| name.starts_with(p))
        {
            set_slice(tid, slice)
        } else {
            false
        };
        n += usize::from(done);
    }
    n
}

/// This process's threads: id and name.
fn threads() -> Vec<(i64, String)> {
    let Ok(dir) = std::fs::read_dir("/proc/self/task") else {
        return Vec::new();
    };
    dir.flatten()
        .filter_map(|t| {
            let tid = t.file_name().to_str()?.parse().ok()?;
            let name = std::fs::read_to_string(t.path().join("comm")).ok()?;
            Some((tid, name.trim().to_string()))
        })
        .collect()
}

/// `struct sched_attr` of `sched_setattr(2)`, its first version (48 bytes).
#[cfg(target_os = "linux")]
#[repr(C)]
struct SchedAttr {
    size: u32,
    policy: u32,
    flags: u64,
    nice: i32,
    priority: u32,
    runtime_ns: u64,
    deadline_ns: u64,
    period_ns: u64,
}

/// `SCHED_OTHER` at the thread's present nice with a slice of `slice_ns` (0: the default)
/// for thread `tid` (0: the caller). Whether the kernel took it.
fn set_slice(tid: i64, slice_ns: u64) -> bool {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: getpriority reads the thread's nice; sched_setattr reads `attr`, which
        // lives across the call and whose `size` field says how long it is.
        unsafe {
            *libc::__errno_location() = 0;
            let nice = libc::getpriority(libc::PRIO_PROCESS, tid as libc::id_t);
            if nice == -1 && *libc::__errno_location() != 0 {
                return false;
            }
            let attr = SchedAttr {
                size: std::mem::size_of::<SchedAttr>() as u32,
                policy: libc::SCHED_OTHER as u32,
                flags: 0,
                nice,
                priority: 0,
                runtime_ns: slice_ns,
                deadline_ns: 0,
                period_ns: 0,
            };
            libc::syscall(
                libc::SYS_sched_setattr,
                tid,
                &attr as *const SchedAttr,
                0u32,
            ) == 0
        }
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = (tid, slice_ns);
        false
    }
}

/// The heavy class of `classes` for thread `tid` (0: the caller). Whether the kernel took it.
fn set_heavy(tid: i64, classes: Classes) -> bool {
    #[cfg(target_os = "linux")]
    {
        let tid = if tid == 0 {
            // SAFETY: gettid has no arguments.
            unsafe { libc::syscall(libc::SYS_gettid) }
        } else {
            tid
        };
        // SAFETY: plain syscalls on one thread of this process; `param` lives across the
        // call.
        unsafe {
            if classes == Classes::Plain {
                let param = libc::sched_param { sched_priority: 0 };
                return libc::sched_setscheduler(tid as libc::pid_t, libc::SCHED_OTHER, &param)
                    == 0
                    && libc::setpriority(libc::PRIO_PROCESS, tid as libc::id_t, 10) == 0;
            }
            // Nice 10 first: it stays where SCHED_IDLE is refused.
            let niced = libc::setpriority(libc::PRIO_PROCESS, tid as libc::id_t, 10) == 0;
            let param = libc::sched_param { sched_priority: 0 };
            let idle = libc::sched_setscheduler(tid as libc::pid_t, libc::SCHED_IDLE, &param) == 0;
            if !idle {
                tracing::debug!("a heavy worker stays at nice 10: SCHED_IDLE refused");
            }
            niced || idle
        }
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = (tid, classes);
        false
    }
}

#[cfg(all(test, target_os = "linux"))]
mod tests {
    use super::*;

    /// Field `k` (1-based, as in proc(5)) of `/proc/thread-self/stat`.
    fn stat_field(k: usize) -> i64 {
        let stat = std::fs::read_to_string("/proc/thread-self/stat").unwrap();
        let after = &stat[stat.rfind(')').unwrap() + 2..];
        after.split(' ').nth(k - 3).unwrap().parse().unwrap()
    }

    /// Whether the kernel grants custom slices (Linux 6.12 and later).
    fn custom_slices() -> bool {
        let r = std::fs::read_to_string("/proc/sys/kernel/osrelease").unwrap_or_default();
        let mut v = r
            .split(|c: char| !c.is_ascii_digit())
            .map(|x| x.parse::<u32>().unwrap_or(0));
        let (major, minor) = (v.next().unwrap_or(0), v.next().unwrap_or(0));
        (major, minor) >= (6, 12)
    }

    /// The slice the kernel gives the calling thread, ns, where it says
    /// (`/proc/thread-self/sched`, kernels with scheduler debugging).
    fn slice_ns() -> Option<u64> {
        let s = std::fs::read_to_string("/proc/thread-self/sched").ok()?;
        let line = s.lines().find(|l| l.starts_with("se.slice"))?;
        line.split(':').nth(1)?.trim().parse().ok()
    }

    #[test]
    fn a_heavy_worker_runs_sched_idle() {
        std::thread::spawn(|| {
            heavy_worker();
            // proc(5): field 41 is the policy (SCHED_IDLE is 5), 19 the nice.
            assert_eq!(stat_field(41), libc::SCHED_IDLE as i64);
        })
        .join()
        .unwrap();
    }

    #[test]
    fn a_latency_thread_asks_for_the_short_slice_and_keeps_its_nice() {
        std::thread::spawn(|| {
            let shown = slice_ns().is_some() && custom_slices();
            latency_thread();
            assert_eq!(stat_field(41), libc::SCHED_OTHER as i64);
            assert_eq!(stat_field(19), 0);
            // Where the kernel shows slices (6.12 and later, scheduler debugging on), the
            // thread has the one it asked for.
            if shown {
                assert_eq!(slice_ns(), Some(LATENCY_SLICE_NS));
            }
        })
        .join()
        .unwrap();
    }
}
