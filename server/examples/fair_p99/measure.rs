//! Measures for `fair_p99`: quantiles, where the slowest steps spent their time, CPU time by
//! thread, process and machine.

use excavator_server::profile;
use std::time::Instant;

/// The `q` quantile of `v` (sorted in place), s.
pub fn quantile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() as f64 * q) as usize).min(v.len() - 1)]
}

/// A good step: its request id, when it was sent, when its reply reached the client's
/// zenoh thread and when it reached the client's task.
pub type Timed = (u64, Instant, Instant, Instant);

/// Where the slowest 1 % of the good client's steps spent their time, against all of them
/// (medians, us): client to the server's callback, the queue, the handler, the reply's
/// send, the reply's way to the client's zenoh thread (the server's tx thread, loopback
/// TCP, the client's rx thread) and from there to the client's task.
pub fn breakdown(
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

/// CPU time of the threads of process `pid` (`None`: this one) so far, s, summed by
/// thread name with its digits dropped (`excavator-light-0` and `-1` together), from
/// `/proc/PID/task/*/stat`.
pub fn cpu_by_thread(pid: Option<u32>) -> std::collections::BTreeMap<String, f64> {
    let tick = 100.0; // USER_HZ on Linux
    let mut out = std::collections::BTreeMap::new();
    let task = pid.map_or("/proc/self/task".to_string(), |p| format!("/proc/{p}/task"));
    let Ok(dir) = std::fs::read_dir(task) else {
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
pub fn cpu_of(pid: u32) -> f64 {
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
pub fn machine() -> (f64, f64) {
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
pub fn add_cpu(
    acc: &mut std::collections::BTreeMap<String, f64>,
    a: &std::collections::BTreeMap<String, f64>,
    b: &std::collections::BTreeMap<String, f64>,
) {
    for (k, x) in b {
        *acc.entry(k.clone()).or_insert(0.0) += x - a.get(k).copied().unwrap_or(0.0);
    }
}

/// CPU time by thread as cores (CPU s / `wall_s`), largest first.
pub fn cores(cpu: &std::collections::BTreeMap<String, f64>, wall_s: f64) -> String {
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
pub fn others(good: &excavator_server::ClientId, samples: &[profile::Sample]) -> String {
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
