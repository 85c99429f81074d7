//! `excavator identify`: fit named plant parameters to machine logs (docs/identify.md).

use excavator_env::PlantParams;
use excavator_identify::fit::Event;
use excavator_identify::free::Free;
use excavator_identify::log::{Limits, Log};
use excavator_identify::stops::EndStops;
use excavator_identify::{identify, Options, Outcome};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};

/// Arguments of `excavator identify`.
#[derive(clap::Args)]
pub struct Args {
    /// Log(s) to fit (CSV, docs/identify.md "Log format"); repeatable.
    #[arg(long, required = true, num_args = 1..)]
    log: Vec<PathBuf>,
    /// Log(s) only predicted, before and after (a held-out validation set); repeatable.
    #[arg(long, num_args = 1..)]
    validate: Vec<PathBuf>,
    /// Base parameter file (JSON or TOML); the defaults without it.
    #[arg(long)]
    params: Option<PathBuf>,
    /// Free parameter `PATH` or `PATH=lo:hi` (path as in the parameter file, e.g.
    /// `hydraulics.valves.arm.meter_in_area_m2`; default bounds x0/2..2 x0); repeatable.
    #[arg(long, required = true, num_args = 1..)]
    free: Vec<String>,
    /// The fitted parameter file (TOML, or JSON if it ends in .json). The report goes
    /// beside it as `NAME.report.json` and `NAME.report.md`, the plot as `NAME.svg`.
    #[arg(long)]
    out: PathBuf,
    /// Target segment length of the multiple shooting, s.
    #[arg(long, default_value_t = 10.0)]
    segment_s: f64,
    /// Hold every k-th segment out of the fit (0: none).
    #[arg(long, default_value_t = 5)]
    holdout_every: usize,
    /// The optimiser stops after PATIENCE x (number of free parameters + 1) evaluations.
    #[arg(long, default_value_t = 10)]
    patience: usize,
    /// Relative standard uncertainty above which a parameter is flagged.
    #[arg(long, default_value_t = 0.01)]
    max_rel_std: f64,
    /// Angle residual weight, deg (default: the resolver's quantisation or noise).
    #[arg(long)]
    sigma_angle_deg: Option<f64>,
    /// Pressure residual weight, bar (default: the transducer noise, at least 1 bar).
    #[arg(long)]
    sigma_pressure_bar: Option<f64>,
    /// Residuals per second of log.
    #[arg(long, default_value_t = 20.0)]
    residual_rate_hz: f64,
    /// What the fit does where a joint is at an end stop: `leave-out` (the contacts are in
    /// no segment; the log restarts after each) or `fit` (through them, with the plant's
    /// end-stop model); the report lists the contacts either way.
    #[arg(long, default_value = "leave-out", value_parser = ["leave-out", "fit"])]
    end_stops: String,
    /// A joint within this of an end of its range (the base parameters') is at its stop,
    /// deg.
    #[arg(long, default_value_t = 0.5)]
    stop_margin_deg: f64,
    /// No progress display.
    #[arg(long)]
    quiet: bool,
}

fn positive(name: &str, v: f64) -> Result<f64, String> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(format!("--{name} must be a positive number, got {v}"))
    }
}

/// The outputs beside `out`: report JSON, report Markdown, plot.
fn beside(out: &Path) -> [PathBuf; 3] {
    let stem = out.with_extension("");
    let s = stem.display().to_string();
    [
        PathBuf::from(format!("{s}.report.json")),
        PathBuf::from(format!("{s}.report.md")),
        PathBuf::from(format!("{s}.svg")),
    ]
}

/// Reads everything, fits, and only then writes: a bad log, path or bound writes nothing.
pub fn run(args: &Args) -> Result<(), String> {
    let base = match &args.params {
        Some(p) => PlantParams::from_file(p).map_err(|e| e.to_string())?,
        None => PlantParams::default(),
    };
    let limits = Limits::of(&base).map_err(|e| e.to_string())?;
    let read = |files: &[PathBuf]| -> Result<Vec<Log>, String> {
        files
            .iter()
            .map(|f| Log::read(f, &limits).map_err(|e| e.to_string()))
            .collect()
    };
    let logs = read(&args.log)?;
    let validation = read(&args.validate)?;
    let free: Vec<Free> = args
        .free
        .iter()
        .map(|s| Free::parse(s, &base).map_err(|e| e.to_string()))
        .collect::<Result<_, _>>()?;
    let mut o = Options::for_params(&base);
    o.segments.segment_s = positive("segment-s", args.segment_s)?;
    o.segments.min_segment_s = o.segments.min_segment_s.min(o.segments.segment_s);
    o.holdout_every = args.holdout_every;
    o.patience = args.patience.max(1);
    o.max_rel_std = positive("max-rel-std", args.max_rel_std)?;
    o.weights.residual_rate_hz = positive("residual-rate-hz", args.residual_rate_hz)?;
    o.segments.end_stops = match args.end_stops.as_str() {
        "fit" => EndStops::Fit,
        _ => EndStops::LeaveOut,
    };
    o.segments.stop_margin_deg = positive("stop-margin-deg", args.stop_margin_deg)?;
    if let Some(v) = args.sigma_angle_deg {
        o.weights.sigma_angle_rad = positive("sigma-angle-deg", v)?.to_radians();
    }
    if let Some(v) = args.sigma_pressure_bar {
        o.weights.sigma_pressure_pa = positive("sigma-pressure-bar", v)? * 1e5;
    }
    for p in std::iter::once(&args.out).chain(&beside(&args.out)) {
        let dir = p.parent().filter(|d| !d.as_os_str().is_empty());
        if let Some(d) = dir {
            if !d.is_dir() {
                return Err(format!("{}: no such directory", d.display()));
            }
        }
    }
    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new_spinner()
    };
    bar.set_style(
        ProgressStyle::with_template("{spinner} {elapsed} {msg}").map_err(|e| e.to_string())?,
    );
    let observe = |e: Event| match e {
        Event::Evaluation { n, cost } => {
            bar.set_message(format!("evaluation {n}, cost {cost:.6e}"));
            bar.tick();
        }
        Event::Jacobian { n } => {
            bar.set_message(format!("Jacobian {n} done"));
            bar.tick();
        }
    };
    let outcome =
        identify(&base, &free, &logs, &validation, &o, &observe).map_err(|e| e.to_string())?;
    bar.finish_and_clear();
    write_outputs(args, &outcome)?;
    print!("{}", outcome.report.to_markdown());
    Ok(())
}

fn write_outputs(args: &Args, o: &Outcome) -> Result<(), String> {
    let [json, md, svg] = beside(&args.out);
    let params = if args.out.extension().is_some_and(|e| e == "json") {
        serde_json::to_string_pretty(&o.fitted).map_err(|e| e.to_string())?
    } else {
        let logs: Vec<String> = args.log.iter().map(|p| p.display().to_string()).collect();
        format!(
            "# Fitted by `excavator identify` from {}; report {}.\n{}",
            logs.join(", "),
            json.display(),
            toml::to_string(&o.fitted).map_err(|e| e.to_string())?
        )
    };
    let report = serde_json::to_string_pretty(&o.report).map_err(|e| e.to_string())?;
    let mut written: Vec<&Path> = Vec::new();
    let result = (|| {
        for (path, text) in [
            (&args.out, &params),
            (&json, &report),
            (&md, &o.report.to_markdown()),
        ] {
            std::fs::write(path, text).map_err(|e| format!("{}: {e}", path.display()))?;
            written.push(path);
        }
        plot(o, &svg)?;
        eprintln!(
            "wrote {}, {}, {}, {}",
            args.out.display(),
            json.display(),
            md.display(),
            svg.display()
        );
        Ok(())
    })();
    if result.is_err() {
        for p in written {
            let _ = std::fs::remove_file(p);
        }
    }
    result
}

/// Logged against simulated (base and fitted) for the plot segment, one panel a channel.
fn plot(o: &Outcome, path: &Path) -> Result<(), String> {
    let p = &o.plot;
    let panels: Vec<crate::plot::Panel<'_>> = p
        .channels
        .iter()
        .map(|c| {
            (
                c.name.as_str(),
                "",
                vec![
                    ("logged".to_string(), c.logged.clone()),
                    ("base parameters".to_string(), c.before.clone()),
                    ("fitted".to_string(), c.after.clone()),
                ],
            )
        })
        .collect();
    crate::plot::panels(
        path,
        &format!("Logged against simulated: {}", p.title),
        "t [s]",
        &p.t,
        &panels,
    )
}
