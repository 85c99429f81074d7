//! `excavator eval`: baselines x scenarios, the paper's tables and figures.

use excavator_baselines::eval::{
    default_grid, machine_ranges, run_named, RunResult, TRAINING_SEED_BASE,
};
use excavator_baselines::transfer::{log_grid, magnitude, Loop};
use excavator_baselines::{BaselineConfig, CONTROLLERS};
use excavator_env::csvfmt::write_row;
use excavator_env::randomize::FittedRanges;
use excavator_env::task::{welch_psd, Contact, Scenario};
use excavator_env::PlantParams;
use indicatif::{ProgressBar, ProgressStyle};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::io::Write;
use std::path::PathBuf;

/// Arguments of `excavator eval`.
#[derive(clap::Args)]
pub struct Args {
    /// Controller(s): tdc, tdcsa-pdss, tdcsa-iss, pid (repeatable). Default: the paper's grid.
    #[arg(long)]
    controller: Vec<String>,
    /// Incline(s), deg (repeatable). Default -30, 0, 30.
    #[arg(long, allow_negative_numbers = true)]
    incline: Vec<f64>,
    /// Contact mode: free, gravel or both. Default free (gravel too in the default grid).
    #[arg(long)]
    contact: Option<String>,
    /// Scenario file (JSON or TOML) or preset name; replaces the incline/contact grid.
    #[arg(long)]
    scenario: Option<String>,
    /// Number of randomised parameter variations per run (seeds 1..=N, N at most 1000: the
    /// tuning's training machines are seeds 1001 on; front mass +/-20 %, payload 0-500 kg,
    /// bulk modulus +/-25 %, valve gains +/-10 %, friction +/-20 %: the baselines' valid
    /// range).
    #[arg(long, default_value_t = 0)]
    seeds: u64,
    /// Controller configuration file (JSON or TOML); missing fields default.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Write CSV time series, a summary and SVG plots here.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print one JSON array of runs on stdout and nothing else.
    #[arg(long)]
    json: bool,
    /// Plant parameter file (JSON or TOML, e.g. one `excavator identify` fitted) for every
    /// run, in place of each scenario's `plant`; its `[soil]`, where it has one, is the
    /// soil of the scraping scenarios (a scenario's soil is its contact's).
    #[arg(long)]
    params: Option<PathBuf>,
    /// With --seeds: draw each seed's plant from an identification report instead of the
    /// default ranges, centred on the fit and scaled by its uncertainty (docs/identify.md).
    #[arg(long, requires = "seeds")]
    randomize_from: Option<PathBuf>,
    /// Scale of the --randomize-from ranges (1: the fit's standard deviation).
    #[arg(long, default_value_t = 1.0, requires = "randomize_from")]
    randomize_scale: f64,
}

fn plan(args: &Args) -> Result<Vec<(String, Scenario, u64)>, String> {
    if args.seeds > TRAINING_SEED_BASE {
        return Err(format!(
            "--seeds {} is over {TRAINING_SEED_BASE}: seeds above it are the tuning's training \
             machines, never used to judge a controller",
            args.seeds
        ));
    }
    for c in &args.controller {
        if !CONTROLLERS.contains(&c.as_str()) {
            return Err(format!(
                "unknown controller `{c}` (known: {})",
                CONTROLLERS.join(", ")
            ));
        }
    }
    let base: Vec<(String, Scenario)> = if let Some(s) = &args.scenario {
        let sc = crate::reference::load_scenario(Some(s))?;
        let ctrls = if args.controller.is_empty() {
            vec!["tdc".into(), "tdcsa-pdss".into(), "tdcsa-iss".into()]
        } else {
            args.controller.clone()
        };
        ctrls.into_iter().map(|c| (c, sc.clone())).collect()
    } else if args.controller.is_empty() && args.incline.is_empty() && args.contact.is_none() {
        default_grid()
    } else {
        let ctrls = if args.controller.is_empty() {
            vec!["tdc".into(), "tdcsa-pdss".into(), "tdcsa-iss".into()]
        } else {
            args.controller.clone()
        };
        let incl = if args.incline.is_empty() {
            vec![-30.0, 0.0, 30.0]
        } else {
            args.incline.clone()
        };
        let modes: Vec<bool> = match args.contact.as_deref() {
            None | Some("free") => vec![false],
            Some("gravel") => vec![true],
            Some("both") => vec![false, true],
            Some(other) => {
                return Err(format!(
                    "--contact must be free, gravel or both, got `{other}`"
                ))
            }
        };
        let mut v = Vec::new();
        for c in &ctrls {
            for &g in &modes {
                for &i in &incl {
                    v.push((
                        c.clone(),
                        if g {
                            Scenario::gravel(i)
                        } else {
                            Scenario::free_space(i)
                        },
                    ));
                }
            }
        }
        v
    };
    let plant = match &args.params {
        Some(p) => Some(PlantParams::from_file(p).map_err(|e| e.to_string())?),
        None => None,
    };
    let fitted = match &args.randomize_from {
        Some(p) => Some(FittedRanges::from_report(p).map_err(|e| e.to_string())?),
        None => None,
    };
    let mut out = Vec::new();
    for (c, mut s) in base {
        if let Some(p) = &plant {
            // A scenario's soil is its contact's (a scenario refuses `plant.soil`): the
            // file's soil, where it has one, is the scraping scenarios'.
            let mut p = p.clone();
            if let (Some(file_soil), Contact::Scraping { soil, .. }) =
                (p.soil.take(), &mut s.contact)
            {
                *soil = file_soil;
            }
            s.plant = p;
        }
        if args.seeds == 0 {
            out.push((c, s, 0));
        } else {
            for seed in 1..=args.seeds {
                let mut s = s.clone();
                match &fitted {
                    Some(f) => {
                        let mut rng = ChaCha8Rng::seed_from_u64(seed);
                        s.plant = f
                            .apply(&s.plant, args.randomize_scale, &mut rng)
                            .map_err(|e| format!("--randomize-from: {e}"))?;
                    }
                    None => s.randomization = machine_ranges(),
                }
                out.push((c.clone(), s, seed));
            }
        }
    }
    Ok(out)
}

/// Entry point.
pub fn run(args: &Args) -> Result<(), String> {
    let cfg = match &args.config {
        Some(p) => BaselineConfig::from_file(p).map_err(|e| e.to_string())?,
        None => BaselineConfig::default(),
    };
    let runs = plan(args)?;
    let keep = args.out.is_some();
    let bar = if runs.len() > 3 {
        ProgressBar::new(runs.len() as u64)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} {msg}").map_err(|e| e.to_string())?,
    );
    let mut results = Vec::new();
    for (c, s, seed) in &runs {
        bar.set_message(format!("{c} {}", s.name));
        results.push(run_named(c, &cfg, s, *seed, keep)?);
        bar.inc(1);
    }
    bar.finish_and_clear();
    if args.json {
        println!("{}", json(&results));
    } else {
        print!("{}", table(&results));
    }
    if let Some(dir) = &args.out {
        write_out(dir, &results, &cfg)?;
        if !args.json {
            println!("wrote CSV, JSON and SVG plots to {}", dir.display());
        }
    }
    Ok(())
}

/// The runs as one JSON array (the fields other tools rely on first).
pub fn json(results: &[RunResult]) -> String {
    let v: Vec<serde_json::Value> = results
        .iter()
        .map(|r| {
            let m = &r.metrics;
            let mut v = serde_json::json!({
                "controller": r.controller,
                "scenario": r.scenario,
                "incline_deg": r.incline_deg,
                "contact": r.contact,
                "seed": r.seed,
                "max_abs_vertical_error_cm": m.max_abs_vertical_error_cm,
                "rms_vertical_error_cm": m.rms_vertical_error_cm,
                "mean_vertical_error_cm": m.mean_vertical_error_cm,
                "max_abs_joint_error_deg": m.max_abs_joint_error_deg,
                "rms_joint_error_deg": m.rms_joint_error_deg,
                "psd_dc": m.psd_dc,
                "effort": m.effort,
                "steps": m.steps,
                "terminated": r.termination,
                // The base.
                "base_pitch_max_deg": r.base_pitch_max_deg,
            });
            // What the ground did: scraping runs only (a free-space run's JSON is as
            // before).
            if let (Some(g), Some(o)) = (&m.soil, v.as_object_mut()) {
                for (k, x) in [
                    ("soil_tangential_force_mean_n", g.tangential_force_mean_n),
                    ("soil_tangential_force_peak_n", g.tangential_force_peak_n),
                    ("soil_normal_force_peak_n", g.normal_force_peak_n),
                    ("soil_cut_m3", g.cut_m3),
                    ("soil_carried_m3", g.carried_m3),
                    ("soil_pile_m3", g.pile_m3),
                    ("soil_spilt_m3", g.spilt_m3),
                ] {
                    o.insert(k.into(), x.into());
                }
            }
            v
        })
        .collect();
    serde_json::to_string(&v).expect("serialisable")
}

/// A text table of the runs.
pub fn table(results: &[RunResult]) -> String {
    let mut s = String::from("controller   scenario      seed | vertical error [cm]: max    rms   mean | max joint error [deg]: boom  arm bucket | PSD DC [cm^2/Hz] | base pitch max [deg]\n");
    for r in results {
        let m = &r.metrics;
        s.push_str(&format!(
            "{:12} {:12} {:5} |                  {:6.2} {:6.2} {:6.2} |                    {:5.2} {:5.2} {:5.2} | {:9.4}        | {:8.4}{}\n",
            r.controller,
            r.scenario,
            r.seed,
            m.max_abs_vertical_error_cm,
            m.rms_vertical_error_cm,
            m.mean_vertical_error_cm,
            m.max_abs_joint_error_deg[0],
            m.max_abs_joint_error_deg[1],
            m.max_abs_joint_error_deg[2],
            m.psd_dc,
            r.base_pitch_max_deg,
            r.termination.as_ref().map_or(String::new(), |t| format!("  (terminated: {t})"))
        ));
        if let Some(g) = &m.soil {
            s.push_str(&format!(
                "{:31}soil: tangential mean {:.0} N (tip below ground), peak {:.0} N; normal peak {:.0} N | cut {:.4} m^3 = bucket {:.4} + pile {:.4} + spilt {:.4}\n",
                "",
                g.tangential_force_mean_n,
                g.tangential_force_peak_n,
                g.normal_force_peak_n,
                g.cut_m3,
                g.carried_m3,
                g.pile_m3,
                g.spilt_m3
            ));
        }
    }
    s
}

fn write_out(
    dir: &std::path::Path,
    results: &[RunResult],
    cfg: &BaselineConfig,
) -> Result<(), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let io = |e: std::io::Error| e.to_string();
    std::fs::write(dir.join("summary.json"), json(results)).map_err(io)?;
    std::fs::write(dir.join("summary.txt"), table(results)).map_err(io)?;
    for r in results {
        let path = dir.join(format!(
            "{}_{}_seed{}.csv",
            r.controller, r.scenario, r.seed
        ));
        let mut w = std::io::BufWriter::new(std::fs::File::create(&path).map_err(io)?);
        writeln!(w, "t,vertical_error_m,e_q_boom_deg,e_q_arm_deg,e_q_bucket_deg,u_boom,u_arm,u_bucket,tde_boom,tde_arm,tde_bucket,s_boom,s_arm,s_bucket,switch_boom,switch_arm,switch_bucket,comp1_boom,comp1_arm,comp1_bucket,comp2_boom,comp2_arm").map_err(io)?;
        for x in &r.series {
            let d = &x.diag;
            write_row(
                &mut w,
                &[
                    x.t,
                    x.vertical_error_m,
                    x.joint_error_deg[0],
                    x.joint_error_deg[1],
                    x.joint_error_deg[2],
                    x.u[0],
                    x.u[1],
                    x.u[2],
                    d.tde[0],
                    d.tde[1],
                    d.tde[2],
                    d.sliding[0],
                    d.sliding[1],
                    d.sliding[2],
                    d.switching[0],
                    d.switching[1],
                    d.switching[2],
                    d.comp_dead_zone[0],
                    d.comp_dead_zone[1],
                    d.comp_dead_zone[2],
                    d.comp_time_lag[0],
                    d.comp_time_lag[1],
                ],
            )
            .map_err(io)?;
        }
    }
    // Figures 12-15: errors over time, one file per scenario, one line per controller.
    let mut scenarios: Vec<String> = results.iter().map(|r| r.scenario.clone()).collect();
    scenarios.dedup();
    for sc in &scenarios {
        let rs: Vec<&RunResult> = results
            .iter()
            .filter(|r| &r.scenario == sc && r.seed == results[0].seed)
            .collect();
        let t: Vec<f64> = rs[0].series.iter().map(|x| x.t).collect();
        let mut panels: Vec<crate::plot::Panel> = Vec::new();
        panels.push((
            "Vertical error of the bucket tip",
            "cm",
            rs.iter()
                .map(|r| {
                    (
                        r.controller.clone(),
                        r.series
                            .iter()
                            .map(|x| x.vertical_error_m * 100.0)
                            .collect(),
                    )
                })
                .collect(),
        ));
        for (j, name) in ["Boom joint error", "Arm joint error", "Bucket joint error"]
            .iter()
            .enumerate()
        {
            panels.push((
                name,
                "deg",
                rs.iter()
                    .map(|r| {
                        (
                            r.controller.clone(),
                            r.series.iter().map(|x| x.joint_error_deg[j]).collect(),
                        )
                    })
                    .collect(),
            ));
        }
        crate::plot::panels(
            &dir.join(format!("errors_{sc}.svg")),
            &format!("{sc}: errors over time"),
            "t [s]",
            &t,
            &panels,
        )?;
    }
    // Figure 16: PSD of the vertical error.
    let mut psd_series = Vec::new();
    let mut freqs = Vec::new();
    for r in results.iter().filter(|r| r.seed == results[0].seed) {
        let cm: Vec<f64> = r
            .series
            .iter()
            .map(|x| x.vertical_error_m * 100.0)
            .collect();
        let (f, p) = welch_psd(&cm, 100.0, excavator_env::task::metrics::PSD_SEGMENT);
        freqs = f;
        psd_series.push((
            format!("{} {}", r.controller, r.scenario),
            p.iter().map(|v| v.max(1e-12).log10()).collect::<Vec<f64>>(),
        ));
    }
    let n = freqs.iter().position(|&f| f > 10.0).unwrap_or(freqs.len());
    let psd_series: Vec<(String, Vec<f64>)> = psd_series
        .into_iter()
        .map(|(k, v)| (k, v[..n].to_vec()))
        .collect();
    crate::plot::panels(
        &dir.join("psd.svg"),
        "PSD of the vertical error (Welch)",
        "f [Hz]",
        &freqs[..n],
        &[("log10 PSD", "log10(cm^2/Hz)", psd_series)],
    )?;
    // Figure 6: Bode magnitude of eqs. 23-24 for the configured gains, per link.
    let w = log_grid(0.01, 100.0, 200);
    let lw: Vec<f64> = w.iter().map(|v| v.log10()).collect();
    let mut panels = Vec::new();
    for (i, name) in ["Boom |E/dH|", "Arm |E/dH|", "Bucket |E/dH|"]
        .iter()
        .enumerate()
    {
        let g = &cfg.gains;
        let db = |lp: Loop| {
            w.iter()
                .map(|&x| 20.0 * magnitude(g, i, lp, x).log10())
                .collect::<Vec<f64>>()
        };
        panels.push((
            *name,
            "dB",
            vec![
                ("TDC".to_string(), db(Loop::Tdc)),
                ("TDCSA-PDSS".to_string(), db(Loop::Pdss)),
                ("TDCSA-ISS".to_string(), db(Loop::Iss)),
            ],
        ));
    }
    crate::plot::panels(
        &dir.join("bode.svg"),
        "Error response to the TDE error (eqs. 23-24)",
        "log10(w [rad/s])",
        &lw,
        &panels,
    )?;
    Ok(())
}
