//! `excavator bench plant`: control steps per second of the plant on one thread.

use excavator_env::{Plant, PlantParams};
use std::path::Path;
use std::time::Instant;

/// Runs the plant benchmark: a 4-minute-equivalent mix of full and partial commands on
/// all three valves (sines of different periods), restarting from the default posture
/// every 10 s of simulated time so the front stays inside its strokes.
pub fn plant(json: bool, seconds: f64, params: Option<&Path>) -> Result<(), String> {
    let params = match params {
        Some(p) => PlantParams::from_file(p).map_err(|e| e.to_string())?,
        None => PlantParams::default(),
    };
    let mut plant = Plant::new(params).map_err(|e| e.to_string())?;
    let dt = plant.control_period();
    let steps = (seconds / dt).round().max(1.0) as u64;
    let posture = Plant::DEFAULT_POSTURE_DEG.map(f64::to_radians);
    // Warm up caches and branch predictors.
    for _ in 0..100 {
        plant.step(&[0.5, -0.5, 0.5]).map_err(|e| e.to_string())?;
    }
    plant.reset(posture).map_err(|e| e.to_string())?;
    let start = Instant::now();
    let taken = plant.substeps_taken();
    let resets =
        excavator_env::open_loop::run_bench_mix(&mut plant, steps).map_err(|e| e.to_string())?;
    let secs = start.elapsed().as_secs_f64();
    let sps = steps as f64 / secs;
    let realtime = sps * dt;
    // The most substeps a control period needs (the stiffest state) and the mean taken:
    // each substep is chosen from the state (`Plant::substep_ceiling`).
    let sub = plant.substep_ceiling();
    let substep_ms = dt / sub as f64 * 1e3;
    let mean = (plant.substeps_taken() - taken) as f64 / steps as f64;
    if json {
        println!(
            "{{\"bench\":\"plant\",\"steps\":{steps},\"seconds\":{secs},\"steps_per_second\":{sps},\"real_time_factor\":{realtime},\"substeps\":{sub},\"substep_ms\":{substep_ms},\"mean_substeps\":{mean},\"resets\":{resets}}}"
        );
    } else {
        println!("plant benchmark (one thread, RK4)");
        println!("  control steps        {steps}");
        println!("  wall time            {secs:.3} s");
        println!("  control steps / s    {sps:.0}");
        println!("  real-time factor     {realtime:.0}x");
        println!("  substeps per step    {mean:.2} on average, ceiling {sub} ({substep_ms:.3} ms)");
    }
    Ok(())
}

/// Runs the episode benchmark: full episodes of the scenario (default free-0, tracking
/// limit lifted so episodes run to their end) with sine commands, reset on end.
pub fn episode(json: bool, seconds: f64, scenario: Option<&str>) -> Result<(), String> {
    let mut s = crate::reference::load_scenario(scenario)?;
    s.limits.max_tracking_error_m = 1e3;
    s.limits.max_dig_depth_m = 1e3;
    let (mut ep, _) = excavator_env::task::Episode::new(s, 0).map_err(|e| e.to_string())?;
    let dt = ep.plant().control_period();
    let steps = (seconds / dt).round().max(1.0) as u64;
    let mut episodes = 1u64;
    // Substeps over every episode (a reset builds a new plant, whose count starts at 0).
    let mut substeps = 0u64;
    let start = Instant::now();
    let mut k_ep = 0u64;
    for _ in 0..steps {
        let t = k_ep as f64 * dt;
        let w = std::f64::consts::TAU;
        let u = [
            0.6 * (w * t / 6.0).sin(),
            0.6 * (w * t / 5.0).cos(),
            0.5 * (w * t / 3.0).sin(),
        ];
        let r = ep.step(&u).map_err(|e| e.to_string())?;
        k_ep += 1;
        if r.terminated || r.truncated {
            substeps += ep.plant().substeps_taken();
            ep.reset(episodes, None).map_err(|e| e.to_string())?;
            episodes += 1;
            k_ep = 0;
        }
    }
    let secs = start.elapsed().as_secs_f64();
    let sps = steps as f64 / secs;
    let mean = (substeps + ep.plant().substeps_taken()) as f64 / steps as f64;
    if json {
        println!("{{\"bench\":\"episode\",\"steps\":{steps},\"episodes\":{episodes},\"seconds\":{secs},\"steps_per_second\":{sps},\"real_time_factor\":{},\"mean_substeps\":{mean}}}", sps * dt);
    } else {
        println!("episode benchmark (one thread: plant + reference + observation + reward)");
        println!("  episode steps        {steps} in {episodes} episodes");
        println!("  wall time            {secs:.3} s");
        println!("  episode steps / s    {sps:.0}");
        println!("  substeps per step    {mean:.2} on average");
        println!("  real-time factor     {:.0}x", sps * dt);
    }
    Ok(())
}

/// `excavator bench serve`: step round trip against a bare zenoh query round trip in the
/// same run, and batched stepping throughput, over loopback with multicast off.
pub fn serve(json: bool, queries: usize) -> Result<(), String> {
    use excavator_protocol::{ActionMode, BatchOp, RequestBody, ResponseBody};
    use excavator_server::{run, Client, Limits, NetConfig, ServeConfig};
    use std::time::Duration;
    let free_port = || {
        std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .map(|a| a.port())
            .map_err(|e| e.to_string())
    };
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| e.to_string())?;
    rt.block_on(async move {
        // Bare zenoh: an echo queryable in its own session.
        let echo_ep = format!("tcp/127.0.0.1:{}", free_port()?);
        let echo_net = NetConfig { listen: vec![echo_ep.clone()], ..Default::default() };
        let echo = zenoh::open(echo_net.zenoh_config()?).await.map_err(|e| e.to_string())?;
        let q = echo.declare_queryable("bench/echo").await.map_err(|e| e.to_string())?;
        tokio::spawn(async move {
            while let Ok(query) = q.recv_async().await {
                // `?n=BYTES` asks for a reply of that size (the size of a batch reply).
                let n = query.parameters().get("n").and_then(|v| v.parse::<usize>().ok());
                let p = match n {
                    Some(n) => vec![0u8; n.min(excavator_protocol::MAX_MESSAGE_BYTES)],
                    None => query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default(),
                };
                let _ = query.reply("bench/echo", p).await;
            }
        });
        // The excavator server.
        let srv_ep = format!("tcp/127.0.0.1:{}", free_port()?);
        let cfg = ServeConfig { server_id: "bench".into(), net: NetConfig { listen: vec![srv_ep.clone()], ..Default::default() }, limits: Limits { max_sessions: 1200, max_sessions_per_client: 1100, ..Limits::default() }, baseline: Default::default(), heavy_cgroup: None };
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let server = tokio::spawn(run(cfg, async move {
            let _ = rx.await;
        }));
        let client_net = NetConfig { connect: vec![echo_ep, srv_ep], ..Default::default() };
        let cs = zenoh::open(client_net.zenoh_config()?).await.map_err(|e| e.to_string())?;
        let mut client = Client::connect(&client_net, "bench", Duration::from_secs(5)).await?;
        for _ in 0..200 {
            if client.request(RequestBody::Spec).await.is_ok() {
                break;
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        let step_payload = excavator_protocol::encode(&excavator_protocol::Request { version: excavator_protocol::PROTOCOL_VERSION, id: 1, body: RequestBody::Step { session: [0; 16], seq: 0, action: vec![0.0; 3] } });
        let bare = |n: usize| {
            let cs = &cs;
            let payload = step_payload.clone();
            async move {
                let mut rtts = Vec::with_capacity(n);
                for _ in 0..n {
                    let t0 = Instant::now();
                    let replies = cs.get("bench/echo").payload(payload.clone()).await.map_err(|e| e.to_string())?;
                    let r = replies.recv_async().await.map_err(|e| e.to_string())?;
                    r.result().map_err(|_| "echo error".to_string())?;
                    rtts.push(t0.elapsed().as_secs_f64());
                }
                Ok::<Vec<f64>, String>(rtts)
            }
        };
        let session = match client.request(RequestBody::CreateSession { scenario_json: String::new(), mode: ActionMode::Direct, seed: 0 }).await?.body {
            ResponseBody::Created { session, .. } => session,
            other => return Err(format!("{other:?}")),
        };
        // Warm-up of both paths.
        bare(200).await?;
        let mut step_rtts = Vec::new();
        let mut seq = 0u64;
        let mut bare_rtts = Vec::new();
        // Interleave blocks so that both see the same machine state.
        for _ in 0..10 {
            bare_rtts.extend(bare(queries / 10).await?);
            step_rtts.extend(timed_steps(&mut client, session, &mut seq, queries / 10).await?);
        }
        let median = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let bare_med = median(&mut bare_rtts);
        let step_med = median(&mut step_rtts);
        // Batched throughput.
        let mut batch_rows = Vec::new();
        for &n in &[1usize, 16, 64, 256] {
            let mut ids = Vec::new();
            for k in 0..n {
                match client.request(RequestBody::CreateSession { scenario_json: String::new(), mode: ActionMode::Direct, seed: k as u64 }).await?.body {
                    ResponseBody::Created { session, .. } => ids.push(session),
                    other => return Err(format!("{other:?}")),
                }
            }
            let rounds = (60_000 / n).clamp(200, 3000);
            let mut sizes = (0usize, 0usize);
            let t0 = Instant::now();
            // Episodes that end are reset inside the next batch (a vector env's autoreset),
            // so every round is one round trip.
            let mut done = vec![false; n];
            let mut seqs = vec![0u64; n];
            let mut steps = 0usize;
            for r in 0..rounds {
                let ops = ids
                    .iter()
                    .zip(done.iter().zip(&seqs))
                    .map(|(id, (&d, &seq))| if d { BatchOp::Reset { session: *id, seq, seed: None, scenario_json: None } } else { BatchOp::Step { session: *id, seq, action: vec![0.3 * (r as f64 * 0.05).sin(), 0.2, -0.1] } })
                    .collect();
                let body = RequestBody::Batch { ops };
                if r == 0 {
                    sizes.0 = excavator_protocol::encode(&excavator_protocol::Request { version: excavator_protocol::PROTOCOL_VERSION, id: 0, body: body.clone() }).len();
                }
                let resp = client.request(body).await?;
                if r == 0 {
                    sizes.1 = excavator_protocol::encode(&resp).len();
                }
                match resp.body {
                    ResponseBody::Batch(v) if v.len() == n => {
                        steps += v.iter().filter(|r| matches!(r, excavator_protocol::BatchResult::Step(_))).count();
                        for ((d, res), seq) in done.iter_mut().zip(&v).zip(seqs.iter_mut()) {
                            *seq += 1;
                            *d = match res {
                                excavator_protocol::BatchResult::Step(s) => s.terminated || s.truncated,
                                excavator_protocol::BatchResult::Reset(_) => false,
                                excavator_protocol::BatchResult::Err(e) => return Err(format!("batch item failed: {e:?}")),
                            };
                        }
                    }
                    other => return Err(format!("unexpected reply {other:?}")),
                }
            }
            let secs = t0.elapsed().as_secs_f64();
            // A bare zenoh query moving the same bytes (request and reply sizes), for the
            // share of the round trip that is transport.
            let key = format!("bench/echo?n={}", sizes.1);
            let payload = vec![0u8; sizes.0];
            let mut same = Vec::new();
            for _ in 0..rounds.min(200) {
                let t = Instant::now();
                let replies = cs.get(&key).payload(payload.clone()).await.map_err(|e| e.to_string())?;
                let rep = replies.recv_async().await.map_err(|e| e.to_string())?;
                rep.result().map_err(|_| "echo error".to_string())?;
                same.push(t.elapsed().as_secs_f64());
            }
            let bare_same = median(&mut same);
            batch_rows.push((n, rounds, steps as f64 / secs, secs / rounds as f64, bare_same, sizes.1));
            for id in ids {
                client.request(RequestBody::Close { session: id }).await?;
            }
        }
        // Fairness: the step p99 of one client, idle and while another client sends
        // batches of 1024 steps over 1024 sessions back to back (the bound: under 5x).
        let p99 = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[(v.len() * 99 / 100).min(v.len() - 1)]
        };
        let mut idle = step_rtts.clone();
        let idle_p99 = p99(&mut idle);
        let mut loader = Client::connect(&client_net, "bench", Duration::from_secs(30)).await?;
        let mut load_ids = Vec::new();
        for k in 0..1024u64 {
            match loader.request(RequestBody::CreateSession { scenario_json: String::new(), mode: ActionMode::Residual, seed: k }).await?.body {
                ResponseBody::Created { session, .. } => load_ids.push(session),
                other => return Err(format!("{other:?}")),
            }
        }
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let load = {
            let stop = stop.clone();
            tokio::spawn(async move {
                let (mut seqs, mut done, mut batches) = (vec![0u64; 1024], vec![false; 1024], 0usize);
                while !stop.load(std::sync::atomic::Ordering::SeqCst) {
                    let ops = load_ids
                        .iter()
                        .zip(done.iter().zip(&seqs))
                        .map(|(id, (&d, &seq))| if d { BatchOp::Reset { session: *id, seq, seed: None, scenario_json: None } } else { BatchOp::Step { session: *id, seq, action: vec![0.1, 0.0, 0.0] } })
                        .collect();
                    match loader.request(RequestBody::Batch { ops }).await?.body {
                        ResponseBody::Batch(v) => {
                            for ((d, r), seq) in done.iter_mut().zip(&v).zip(seqs.iter_mut()) {
                                *seq += 1;
                                *d = matches!(r, excavator_protocol::BatchResult::Step(s) if s.terminated || s.truncated);
                            }
                        }
                        other => return Err(format!("{other:?}")),
                    }
                    batches += 1;
                }
                loader.close().await?;
                Ok::<usize, String>(batches)
            })
        };
        tokio::time::sleep(Duration::from_millis(300)).await;
        let mut loaded = timed_steps(&mut client, session, &mut seq, queries).await?;
        stop.store(true, std::sync::atomic::Ordering::SeqCst);
        let batches = load.await.map_err(|e| e.to_string())??;
        let loaded_p99 = p99(&mut loaded);
        // Fair shares: another client keeps 128 resets in flight (one per
        // session, each sent again as soon as it is answered; the server holds at most
        // `max_in_flight_per_client` of them, the rest come back `QuotaExceeded` at once).
        // The stepping client's step p99 beside it, and how many of its resets are refused.
        let flooder = std::sync::Arc::new(Client::connect(&client_net, "bench", Duration::from_secs(30)).await?);
        let mut flood_ids = Vec::new();
        for k in 0..128u64 {
            let body = RequestBody::CreateSession { scenario_json: String::new(), mode: ActionMode::Residual, seed: k };
            let bytes = excavator_protocol::encode(&excavator_protocol::Request { version: excavator_protocol::PROTOCOL_VERSION, id: k, body });
            match excavator_protocol::decode_response(&flooder.request_bytes(bytes).await?).map_err(|e| e.to_string())?.body {
                ResponseBody::Created { session, .. } => flood_ids.push(session),
                other => return Err(format!("{other:?}")),
            }
        }
        let mut idle_before = Vec::new();
        for _ in 0..20 {
            idle_before.extend(timed_steps(&mut client, session, &mut seq, (queries / 20).max(1)).await?);
            match client.request(RequestBody::Reset { session, seq, seed: None, scenario_json: None }).await?.body {
                ResponseBody::Reset(_) => seq += 1,
                other => return Err(format!("{other:?}")),
            }
        }
        let idle_before_p99 = p99(&mut idle_before);
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let mut flood = tokio::task::JoinSet::new();
        for session in flood_ids {
            let (flooder, stop) = (flooder.clone(), stop.clone());
            flood.spawn(async move {
                let (mut seq, mut refused, mut applied) = (0u64, 0usize, 0usize);
                while !stop.load(std::sync::atomic::Ordering::SeqCst) {
                    let body = RequestBody::Reset { session, seq, seed: None, scenario_json: None };
                    let bytes = excavator_protocol::encode(&excavator_protocol::Request { version: excavator_protocol::PROTOCOL_VERSION, id: seq, body });
                    let Ok(reply) = flooder.request_bytes(bytes).await else { continue };
                    match excavator_protocol::decode_response(&reply).map(|r| r.body) {
                        Ok(ResponseBody::Reset(_)) => {
                            seq += 1;
                            applied += 1;
                        }
                        _ => {
                            refused += 1;
                            // A refused one is sent again after a pause, as a client would.
                            tokio::time::sleep(Duration::from_millis(10)).await;
                        }
                    }
                }
                (applied, refused)
            });
        }
        tokio::time::sleep(Duration::from_millis(300)).await;
        let (mut flooded, mut good_resets_refused) = (Vec::new(), 0usize);
        // The flooded steps are compared with idle ones measured just before the flood
        // (back to back, so that both see the same machine), not with the first phase's.
        for _ in 0..20 {
            flooded.extend(timed_steps(&mut client, session, &mut seq, (queries / 20).max(1)).await?);
            match client.request(RequestBody::Reset { session, seq, seed: None, scenario_json: None }).await?.body {
                ResponseBody::Reset(_) => seq += 1,
                _ => good_resets_refused += 1,
            }
        }
        stop.store(true, std::sync::atomic::Ordering::SeqCst);
        let (mut flood_applied, mut flood_refused) = (0usize, 0usize);
        while let Some(r) = flood.join_next().await {
            let (a, f) = r.map_err(|e| e.to_string())?;
            flood_applied += a;
            flood_refused += f;
        }
        let flooded_p99 = p99(&mut flooded);
        client.close().await?;
        let _ = tx.send(());
        server.await.map_err(|e| e.to_string())??;
        if json {
            let rows: Vec<String> = batch_rows
                .iter()
                .map(|(n, r, sps, rtt, bare, bytes)| format!("{{\"sessions\":{n},\"requests\":{r},\"env_steps_per_second\":{sps},\"request_rtt_s\":{rtt},\"bare_rtt_same_bytes_s\":{bare},\"reply_bytes\":{bytes}}}"))
                .collect();
            println!(
                "{{\"bench\":\"serve\",\"bare_rtt_median_s\":{bare_med},\"step_rtt_median_s\":{step_med},\"ratio\":{},\"queries\":{},\"batches\":[{}],\"step_p99_idle_s\":{idle_p99},\"step_p99_beside_1024_batches_s\":{loaded_p99},\"p99_ratio\":{},\"load_batches\":{batches},\"step_p99_idle_before_flood_s\":{idle_before_p99},\"step_p99_beside_128_in_flight_s\":{flooded_p99},\"p99_ratio_beside_128_in_flight\":{},\"good_resets_refused\":{good_resets_refused},\"flood_resets_applied\":{flood_applied},\"flood_requests_refused\":{flood_refused}}}",
                step_med / bare_med,
                step_rtts.len(),
                rows.join(","),
                loaded_p99 / idle_p99,
                flooded_p99 / idle_before_p99
            );
        } else {
            println!("serve benchmark (loopback, multicast off, {} queries each, medians)", step_rtts.len());
            println!("  bare zenoh query RTT   {:8.1} us", bare_med * 1e6);
            println!("  step RTT               {:8.1} us   ({:.2}x bare)", step_med * 1e6, step_med / bare_med);
            println!("  sessions/request   requests   env steps/s   request RTT   bare RTT, same bytes   reply bytes");
            for (n, r, sps, rtt, bare, bytes) in &batch_rows {
                println!("  {n:16} {r:10} {sps:13.0}   {:8.1} us   {:17.1} us   {bytes:11}", rtt * 1e6, bare * 1e6);
            }
            println!("  step p99 idle          {:8.1} us", idle_p99 * 1e6);
            println!("  step p99 beside 1024-session batches {:8.1} us   ({:.2}x idle; {batches} batches ran meanwhile)", loaded_p99 * 1e6, loaded_p99 / idle_p99);
            println!("  step p99 beside a client with 128 resets in flight {:8.1} us   ({:.2}x the {:.1} us idle just before); its resets: {flood_applied} applied, {flood_refused} refused; the stepping client's 20 resets: {good_resets_refused} refused", flooded_p99 * 1e6, flooded_p99 / idle_before_p99, idle_before_p99 * 1e6);
        }
        Ok(())
    })
}

/// `n` single-session step requests one after another (a reset when the episode ends), each
/// timed from send to reply, s; `seq` is the session's sequence number, kept up to date.
async fn timed_steps(
    client: &mut excavator_server::Client,
    session: excavator_protocol::SessionId,
    seq: &mut u64,
    n: usize,
) -> Result<Vec<f64>, String> {
    use excavator_protocol::{RequestBody, ResponseBody};
    let mut rtts = Vec::with_capacity(n);
    for k in 0..n {
        let t0 = Instant::now();
        let action = vec![0.3 * ((k as f64) * 0.1).sin(), 0.2, -0.1];
        let r = client
            .request(RequestBody::Step {
                session,
                seq: *seq,
                action,
            })
            .await?;
        rtts.push(t0.elapsed().as_secs_f64());
        let ended = match r.body {
            ResponseBody::Step(s) => {
                *seq += 1;
                s.terminated || s.truncated
            }
            _ => true,
        };
        if ended {
            let reset = RequestBody::Reset {
                session,
                seq: *seq,
                seed: None,
                scenario_json: None,
            };
            if let ResponseBody::Reset(_) = client.request(reset).await?.body {
                *seq += 1;
            }
        }
    }
    Ok(rtts)
}
