//! `excavator bench batch`: the server's batch path in process, without the network: `N`
//! sessions stepped by one `Batch` request per round through [`Sessions::handle_bytes`]
//! (decode, the persistent pool on all cores, reply building and encoding), beside the
//! same episodes stepped one after another on one thread through the closed loop alone.
//! The ratio of the two is what the batch path makes of the cores; the difference between
//! the one-thread rate and the closed loop's is what the request costs per op.

use excavator_baselines::{make, BaselineConfig, ClosedLoop, Residual};
use excavator_env::task::Scenario;
use excavator_protocol::{
    decode_response, encode, ActionMode, BatchOp, BatchResult, Request, RequestBody, ResponseBody,
    PROTOCOL_VERSION,
};
use excavator_server::{Limits, Sessions};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::time::Instant;

/// Runs the benchmark: `n` residual sessions of `scenario` (default: the server's
/// default scenario), `rounds` batches of random residual actions in [-0.3, 0.3].
pub fn batch(json: bool, n: usize, rounds: usize, scenario: Option<&str>) -> Result<(), String> {
    let text = match scenario {
        Some(s) => {
            let sc = crate::reference::load_scenario(Some(s))?;
            serde_json::to_string(&sc).map_err(|e| e.to_string())?
        }
        None => String::new(),
    };
    let limits = Limits {
        max_sessions: n.max(1) + 8,
        max_sessions_per_client: n.max(1) + 8,
        max_batch: n.max(1024),
        ..Limits::default()
    };
    let sessions = Sessions::new("bench", limits, BaselineConfig::default());
    let request = |id: u64, body: RequestBody| {
        encode(&Request {
            version: PROTOCOL_VERSION,
            id,
            body,
        })
    };
    let mut ids = Vec::with_capacity(n);
    for k in 0..n {
        let reply = sessions.handle_bytes(
            &request(
                k as u64,
                RequestBody::CreateSession {
                    scenario_json: text.clone(),
                    mode: ActionMode::Residual,
                    seed: k as u64,
                },
            ),
            0.0,
        );
        match decode_response(&reply).map_err(|e| e.to_string())?.body {
            ResponseBody::Created { session, .. } => ids.push(session),
            other => return Err(format!("create: {other:?}")),
        }
    }
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let actions: Vec<Vec<[f64; 3]>> = (0..rounds)
        .map(|_| {
            (0..n)
                .map(|_| [0; 3].map(|_: i32| rng.random_range(-0.3..0.3)))
                .collect()
        })
        .collect();
    // The server's batch path.
    let mut seqs = vec![0u64; n];
    let mut done = vec![false; n];
    let (mut steps, mut resets) = (0usize, 0usize);
    let t0 = Instant::now();
    for (r, acts) in actions.iter().enumerate() {
        let ops = ids
            .iter()
            .zip(acts)
            .enumerate()
            .map(|(k, (id, a))| {
                if done[k] {
                    BatchOp::Reset {
                        session: *id,
                        seq: seqs[k],
                        seed: None,
                        scenario_json: None,
                    }
                } else {
                    BatchOp::Step {
                        session: *id,
                        seq: seqs[k],
                        action: a.to_vec(),
                    }
                }
            })
            .collect();
        let reply = sessions.handle_bytes(&request(r as u64, RequestBody::Batch { ops }), 0.0);
        let ResponseBody::Batch(results) = decode_response(&reply).map_err(|e| e.to_string())?.body
        else {
            return Err("batch refused".into());
        };
        for (k, res) in results.iter().enumerate() {
            seqs[k] += 1;
            done[k] = match res {
                BatchResult::Step(s) => {
                    steps += 1;
                    s.terminated || s.truncated
                }
                BatchResult::Reset(_) => {
                    resets += 1;
                    false
                }
                BatchResult::Err(e) => return Err(format!("op {k}: {e:?}")),
            };
        }
    }
    let served = t0.elapsed().as_secs_f64();
    // The same episodes, one thread, the closed loop alone.
    let sc = match scenario {
        Some(s) => crate::reference::load_scenario(Some(s))?,
        None => Scenario::default(),
    };
    let mut loops = Vec::with_capacity(n);
    for k in 0..n {
        let iss = make("tdcsa-iss", &BaselineConfig::default(), 0.01).map_err(|e| e.to_string())?;
        loops.push(
            ClosedLoop::new(sc.clone(), k as u64, Some(iss), Residual::default())
                .map_err(|e| e.to_string())?
                .0,
        );
    }
    let mut done = vec![false; n];
    let mut seeds: Vec<u64> = (0..n as u64).collect();
    let mut direct_steps = 0usize;
    let t1 = Instant::now();
    for acts in &actions {
        for (k, lp) in loops.iter_mut().enumerate() {
            if done[k] {
                seeds[k] += 1;
                lp.reset(seeds[k], None).map_err(|e| e.to_string())?;
                done[k] = false;
                continue;
            }
            let s = lp.step(&acts[k]).map_err(|e| e.to_string())?;
            direct_steps += 1;
            done[k] = s.result.terminated || s.result.truncated;
        }
    }
    let direct = t1.elapsed().as_secs_f64();
    let (sps, dps) = (steps as f64 / served, direct_steps as f64 / direct);
    let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
    if json {
        println!("{{\"bench\":\"batch\",\"sessions\":{n},\"rounds\":{rounds},\"steps\":{steps},\"resets\":{resets},\"cores\":{cores},\"served_steps_per_second\":{sps},\"one_thread_steps_per_second\":{dps},\"ratio\":{}}}", sps / dps);
    } else {
        println!("batch benchmark (in process: Sessions::handle_bytes, no network; {cores} cores)");
        println!("  sessions x rounds          {n} x {rounds} ({steps} steps, {resets} resets)");
        println!("  batch path                 {sps:.0} env steps/s");
        println!("  closed loop, one thread    {dps:.0} env steps/s");
        println!("  ratio                      {:.2}x", sps / dps);
    }
    Ok(())
}
