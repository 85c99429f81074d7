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
    let per_episode = (10.0 / dt) as u64;
    let posture = Plant::DEFAULT_POSTURE_DEG.map(f64::to_radians);
    // Warm up caches and branch predictors.
    for _ in 0..100 {
        plant.step(&[0.5, -0.5, 0.5]).map_err(|e| e.to_string())?;
    }
    plant.reset(posture).map_err(|e| e.to_string())?;
    let start = Instant::now();
    let mut resets = 0;
    for k in 0..steps {
        let t = (k % per_episode) as f64 * dt;
        if k % per_episode == 0 && k > 0 {
            plant.reset(posture).map_err(|e| e.to_string())?;
            resets += 1;
        }
        let w = std::f64::consts::TAU;
        let u = [0.9 * (w * t / 6.0).sin(), 0.8 * (w * t / 5.0).sin(), 0.7 * (w * t / 3.0).sin()];
        plant.step(&u).map_err(|e| e.to_string())?;
    }
    let secs = start.elapsed().as_secs_f64();
    let sps = steps as f64 / secs;
    let realtime = sps * dt;
    let sub = plant.substeps();
    let substep_ms = dt / sub as f64 * 1e3;
    if json {
        println!(
            "{{\"bench\":\"plant\",\"steps\":{steps},\"seconds\":{secs},\"steps_per_second\":{sps},\"real_time_factor\":{realtime},\"substeps\":{sub},\"substep_ms\":{substep_ms},\"resets\":{resets}}}"
        );
    } else {
        println!("plant benchmark (one thread, RK4)");
        println!("  control steps        {steps}");
        println!("  wall time            {secs:.3} s");
        println!("  control steps / s    {sps:.0}");
        println!("  real-time factor     {realtime:.0}x");
        println!("  substeps per step    {sub} ({substep_ms:.3} ms)");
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
    let start = Instant::now();
    let mut k_ep = 0u64;
    for _ in 0..steps {
        let t = k_ep as f64 * dt;
        let w = std::f64::consts::TAU;
        let u = [0.6 * (w * t / 6.0).sin(), 0.6 * (w * t / 5.0).cos(), 0.5 * (w * t / 3.0).sin()];
        let r = ep.step(&u).map_err(|e| e.to_string())?;
        k_ep += 1;
        if r.terminated || r.truncated {
            ep.reset(episodes, None).map_err(|e| e.to_string())?;
            episodes += 1;
            k_ep = 0;
        }
    }
    let secs = start.elapsed().as_secs_f64();
    let sps = steps as f64 / secs;
    if json {
        println!("{{\"bench\":\"episode\",\"steps\":{steps},\"episodes\":{episodes},\"seconds\":{secs},\"steps_per_second\":{sps},\"real_time_factor\":{}}}", sps * dt);
    } else {
        println!("episode benchmark (one thread: plant + reference + observation + reward)");
        println!("  episode steps        {steps} in {episodes} episodes");
        println!("  wall time            {secs:.3} s");
        println!("  episode steps / s    {sps:.0}");
        println!("  real-time factor     {:.0}x", sps * dt);
    }
    Ok(())
}
