//! The guard on what a step costs: exact counts (substeps and evaluations of the
//! derivative per control step) on fixed workloads, compared with the budget checked in at
//! `results/cost_budget.json`. Counts, not timings: they are the same on every machine and
//! under any load, so the guard cannot be fooled by noise. A change that makes a workload
//! more than 10 % dearer fails here until the budget is raised in the same commit, and
//! one that makes it more than 10 % cheaper fails until the budget is lowered (so the
//! guard stays tight). `COST_BUDGET_WRITE=1` rewrites the budget from the counts of the
//! tree under test; timings stay in the benchmarks (`excavator bench`).
//!
//! The workloads: the open-loop command mix of `excavator bench plant` (2,000 control
//! steps, restarted every 10 s), and one whole episode of TDCSA-ISS with a zero residual
//! (what a residual session of the server runs) on each scenario of the paper's grid and
//! each cut preset, seed 0.

use excavator_baselines::{make, BaselineConfig, ClosedLoop, Residual};
use excavator_env::task::scenario::{CUT_PRESETS, PRESETS};
use excavator_env::task::Scenario;
use excavator_env::{Plant, PlantParams};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// How much dearer or cheaper than its budget a workload may be, fraction.
const TOLERANCE: f64 = 0.10;

/// What a workload cost per control step.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Cost {
    steps: u64,
    substeps_per_step: f64,
    evaluations_per_step: f64,
}

fn budget_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../results/cost_budget.json")
}

/// `excavator bench plant`'s command mix: sines of 6, 5 and 3 s on boom, arm and bucket,
/// restarted from the default posture every 10 s of simulated time.
fn plant_mix(steps: u64) -> Cost {
    let mut plant = Plant::new(PlantParams::default()).unwrap();
    let (s0, e0) = (plant.substeps_taken(), plant.derivative_evaluations());
    excavator_env::open_loop::run_bench_mix(&mut plant, steps).unwrap();
    Cost {
        steps,
        substeps_per_step: (plant.substeps_taken() - s0) as f64 / steps as f64,
        evaluations_per_step: (plant.derivative_evaluations() - e0) as f64 / steps as f64,
    }
}

/// One episode of TDCSA-ISS with a zero residual on `name`, seed 0.
fn episode(name: &str) -> Cost {
    let sc = Scenario::preset(name).unwrap();
    let iss = make("tdcsa-iss", &BaselineConfig::default(), 0.01).unwrap();
    let (mut lp, _) = ClosedLoop::new(sc, 0, Some(iss), Residual::default()).unwrap();
    let plant = lp.episode().plant();
    let (s0, e0) = (plant.substeps_taken(), plant.derivative_evaluations());
    let mut steps = 0;
    loop {
        let r = lp.step(&[0.0; 3]).unwrap();
        steps += 1;
        if r.result.terminated || r.result.truncated {
            break;
        }
    }
    let plant = lp.episode().plant();
    Cost {
        steps,
        substeps_per_step: (plant.substeps_taken() - s0) as f64 / steps as f64,
        evaluations_per_step: (plant.derivative_evaluations() - e0) as f64 / steps as f64,
    }
}

fn measure() -> BTreeMap<String, Cost> {
    let mut out = BTreeMap::new();
    out.insert("plant-mix".to_string(), plant_mix(2000));
    for name in PRESETS.iter().chain(CUT_PRESETS.iter()) {
        out.insert(format!("episode/{name}"), episode(name));
    }
    out
}

fn to_json(costs: &BTreeMap<String, Cost>) -> String {
    let rows: Vec<String> = costs
        .iter()
        .map(|(k, c)| {
            format!(
                "    \"{k}\": {{\"steps\": {}, \"substeps_per_step\": {:.4}, \"evaluations_per_step\": {:.4}}}",
                c.steps, c.substeps_per_step, c.evaluations_per_step
            )
        })
        .collect();
    format!(
        "{{\n  \"about\": \"Exact cost per control step of fixed workloads (baselines/tests/cost): substeps and evaluations of the derivative. Written by COST_BUDGET_WRITE=1 cargo test --release -p excavator-baselines --test all cost::; the guard fails when a workload is more than 10 % dearer or cheaper than this.\",\n  \"workloads\": {{\n{}\n  }}\n}}\n",
        rows.join(",\n")
    )
}

fn from_json(text: &str) -> BTreeMap<String, Cost> {
    let v: serde_json::Value =
        serde_json::from_str(text).expect("results/cost_budget.json is JSON");
    let w = v["workloads"].as_object().expect("a `workloads` object");
    w.iter()
        .map(|(k, c)| {
            let f = |n: &str| {
                c[n].as_f64()
                    .unwrap_or_else(|| panic!("{k}: no number `{n}`"))
            };
            (
                k.clone(),
                Cost {
                    steps: f("steps") as u64,
                    substeps_per_step: f("substeps_per_step"),
                    evaluations_per_step: f("evaluations_per_step"),
                },
            )
        })
        .collect()
}

/// The ratio's verdict: `None` within the tolerance, else why not.
fn verdict(what: &str, now: f64, budget: f64) -> Option<String> {
    let r = now / budget;
    if r > 1.0 + TOLERANCE {
        Some(format!("{what}: {now:.3} per step, {:.1} % dearer than the budget's {budget:.3}: find why, or raise the budget in the same commit (COST_BUDGET_WRITE=1)", (r - 1.0) * 100.0))
    } else if r < 1.0 - TOLERANCE {
        Some(format!("{what}: {now:.3} per step, {:.1} % cheaper than the budget's {budget:.3}: lower the budget in the same commit (COST_BUDGET_WRITE=1) so that the guard stays tight", (1.0 - r) * 100.0))
    } else {
        None
    }
}

/// Every workload within 10 % of its budget, in substeps and in evaluations per step; the
/// same workloads as the budget's.
#[test]
fn every_workload_costs_what_its_budget_says() {
    let now = measure();
    println!(
        "{:<40} {:>6} {:>10} {:>12}",
        "workload", "steps", "substeps", "evaluations"
    );
    for (k, c) in &now {
        println!(
            "{k:<40} {:>6} {:>10.3} {:>12.3}",
            c.steps, c.substeps_per_step, c.evaluations_per_step
        );
    }
    if std::env::var_os("COST_BUDGET_WRITE").is_some() {
        std::fs::write(budget_path(), to_json(&now)).unwrap();
        println!("wrote {}", budget_path().display());
        return;
    }
    let text = std::fs::read_to_string(budget_path()).expect("results/cost_budget.json");
    let budget = from_json(&text);
    assert_eq!(
        budget.keys().collect::<Vec<_>>(),
        now.keys().collect::<Vec<_>>(),
        "the budget's workloads are not the guard's: rewrite it (COST_BUDGET_WRITE=1)"
    );
    let mut failures = Vec::new();
    for (k, c) in &now {
        let b = &budget[k];
        failures.extend(verdict(
            &format!("{k} substeps"),
            c.substeps_per_step,
            b.substeps_per_step,
        ));
        failures.extend(verdict(
            &format!("{k} evaluations"),
            c.evaluations_per_step,
            b.evaluations_per_step,
        ));
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The verdict itself: 11 % dearer and 11 % cheaper fail, 9 % either way passes.
#[test]
fn the_verdict_fails_beyond_ten_percent_either_way() {
    assert!(verdict("x", 1.11, 1.0).is_some());
    assert!(verdict("x", 0.89, 1.0).is_some());
    assert!(verdict("x", 1.09, 1.0).is_none());
    assert!(verdict("x", 0.91, 1.0).is_none());
}
