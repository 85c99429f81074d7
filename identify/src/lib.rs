//! Identification of the excavator plant's parameters from a machine's logs
//! (docs/identify.md).
//!
//! - [`log`]: the log format (CSV), read with typed errors naming row and column, and
//!   written by `excavator simulate --log-out`;
//! - [`segment`]: multiple shooting, the logs cut into segments that each restart from
//!   the logged state;
//! - [`stops`]: the end-stop contacts of a log, left out of the segments or fitted;
//! - [`free`]: the free parameters (paths into the parameter file, with bounds);
//! - [`fit`]: simulation-error least squares, Levenberg-Marquardt, the Jacobian in
//!   parallel;
//! - [`report`]: uncertainty, identifiability, the report;
//! - [`excite`]: the excitation recipe.
//!
//! [`identify`] runs the whole fit.
#![warn(missing_docs)]

pub mod excite;
pub mod fit;
pub mod free;
pub mod log;
pub mod mismatch;
pub mod report;
pub mod segment;
pub mod stops;

use excavator_env::{ParamError, PlantParams};
use fit::{minimise, Event, Problem, Weights};
use free::Free;
use log::{Log, PRESSURE_COLUMNS};
use rayon::prelude::*;
use report::{Errors, ParamReport, Report, StopReport};
use segment::{cut, segment_params, simulate, Segment, SegmentOptions};

/// Why an identification cannot run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IdentifyError {
    /// The logs give no segment to fit.
    #[error("the logs give no segment of at least {min_s} s to fit")]
    NoSegments {
        /// The shortest segment kept, s.
        min_s: f64,
    },
    /// No free parameter.
    #[error("no free parameter given (--free PATH[=lo:hi])")]
    NoFree,
    /// A free parameter appears twice.
    #[error("free parameter `{0}` given twice")]
    Duplicate(String),
    /// The parameters (with a log's payload or soil) do not validate.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// A parameter path failed.
    #[error(transparent)]
    Path(#[from] excavator_env::params::path::PathError),
}

/// Options of [`identify`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    /// How the logs are cut.
    pub segments: SegmentOptions,
    /// Residual weights and the difference step.
    pub weights: Weights,
    /// Every k-th segment of the fit logs is held out of the fit (0: none). Default 5.
    pub holdout_every: usize,
    /// The optimiser stops after `patience x (n + 1)` evaluations. Default 10.
    pub patience: usize,
    /// A parameter whose relative standard uncertainty exceeds this is not identifiable,
    /// 1. Default 0.01.
    pub max_rel_std: f64,
    /// A direction whose singular value is below this fraction of the largest is flat, 1.
    /// Default 1e-3.
    pub flat_ratio: f64,
    /// The parameters held fixed that a structured residual is screened against
    /// ([`mismatch`]). Default [`mismatch::DEFAULT_SCREEN`].
    pub screen: &'static [&'static str],
}

impl Options {
    /// Defaults, with the residual weights of `base`'s sensors and its joint ranges'
    /// ends as the end stops.
    pub fn for_params(base: &PlantParams) -> Self {
        Self {
            segments: SegmentOptions {
                joint_range_rad: log::Limits::of(base).ok().map(|l| l.joint_range_rad),
                ..SegmentOptions::default()
            },
            weights: Weights::from_sensors(base),
            holdout_every: 5,
            patience: 10,
            max_rel_std: 0.01,
            flat_ratio: 1e-3,
            screen: &mismatch::DEFAULT_SCREEN,
        }
    }
}

/// One trace to plot: logged against simulated with the base and the fitted parameters.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PlotData {
    /// Which log and time span, for the title.
    pub title: String,
    /// Time, s.
    pub t: Vec<f64>,
    /// One per angle and logged pressure.
    pub channels: Vec<Channel>,
}

/// One channel of [`PlotData`]: angles in deg, pressures in bar.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Channel {
    /// Name with unit, for the panel's title.
    pub name: String,
    /// As logged.
    pub logged: Vec<f64>,
    /// Simulated with the base parameters.
    pub before: Vec<f64>,
    /// Simulated with the fitted parameters.
    pub after: Vec<f64>,
}

/// What [`identify`] returns.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// The base parameters with the fitted values.
    pub fitted: PlantParams,
    /// The report.
    pub report: Report,
    /// The first held-out segment (else the first segment), before and after.
    pub plot: PlotData,
}

/// Sums of squared errors over a set of segments.
#[derive(Default)]
struct Sums {
    /// Angle errors per joint, deg^2.
    angle: [f64; 3],
    /// Pressure errors, bar^2.
    pressure: f64,
    /// Pressure samples.
    n_pressure: usize,
    /// Rows.
    rows: usize,
    /// Logged time, s.
    seconds: f64,
}

/// RMS errors of `params` on `segs` of `logs` (every row but each segment's first).
pub fn errors(logs: &[Log], segs: &[Segment], params: &PlantParams) -> Result<Errors, ParamError> {
    let parts: Vec<Result<Sums, ParamError>> = segs
        .par_iter()
        .map(|seg| {
            let log = &logs[seg.log];
            let p = segment_params(log, seg, params)?;
            let tr = simulate(log, seg, &p)?;
            let mut e = Sums::default();
            for (k, r) in (seg.start + 1..=seg.end).enumerate() {
                let s = &log.samples[r];
                for (j, sq) in e.angle.iter_mut().enumerate() {
                    *sq += (tr.q[k + 1][j] - s.q[j]).to_degrees().powi(2);
                }
                for (c, v) in s.p.iter().enumerate() {
                    if let Some(v) = v {
                        e.pressure += ((tr.p[k + 1][c] - v) * 1e-5).powi(2);
                        e.n_pressure += 1;
                    }
                }
            }
            e.rows = seg.end - seg.start;
            e.seconds = log.samples[seg.end].t - log.samples[seg.start].t;
            Ok(e)
        })
        .collect();
    let mut t = Sums::default();
    for p in parts {
        let e = p?;
        for (a, b) in t.angle.iter_mut().zip(e.angle) {
            *a += b;
        }
        t.pressure += e.pressure;
        t.n_pressure += e.n_pressure;
        t.rows += e.rows;
        t.seconds += e.seconds;
    }
    let nn = t.rows.max(1) as f64;
    let sq = t.angle;
    Ok(Errors {
        rms_angle_deg: sq.map(|v| (v / nn).sqrt()),
        rms_angle_deg_all: ((sq[0] + sq[1] + sq[2]) / (3.0 * nn)).sqrt(),
        rms_pressure_bar: (t.n_pressure > 0).then(|| (t.pressure / t.n_pressure as f64).sqrt()),
        segments: segs.len(),
        seconds: t.seconds,
    })
}

fn plot_data(
    logs: &[Log],
    seg: &Segment,
    before: &PlantParams,
    after: &PlantParams,
) -> Result<PlotData, ParamError> {
    let log = &logs[seg.log];
    let s = &log.samples[seg.start..=seg.end];
    let tb = simulate(log, seg, &segment_params(log, seg, before)?)?;
    let ta = simulate(log, seg, &segment_params(log, seg, after)?)?;
    let mut channels = Vec::new();
    for (j, name) in ["boom", "arm", "bucket"].iter().enumerate() {
        channels.push(Channel {
            name: format!("{name} angle [deg]"),
            logged: s.iter().map(|r| r.q[j].to_degrees()).collect(),
            before: tb.q.iter().map(|q| q[j].to_degrees()).collect(),
            after: ta.q.iter().map(|q| q[j].to_degrees()).collect(),
        });
    }
    for (c, name) in PRESSURE_COLUMNS.iter().enumerate() {
        if s.iter().all(|r| r.p[c].is_some()) {
            channels.push(Channel {
                name: format!("{} [bar]", name.trim_end_matches("_pa")),
                logged: s.iter().map(|r| r.p[c].unwrap_or(0.0) * 1e-5).collect(),
                before: tb.p.iter().map(|p| p[c] * 1e-5).collect(),
                after: ta.p.iter().map(|p| p[c] * 1e-5).collect(),
            });
        }
    }
    Ok(PlotData {
        title: format!(
            "{}, t = {:.1}-{:.1} s",
            log.source,
            s[0].t,
            s[s.len() - 1].t
        ),
        t: s.iter().map(|r| r.t).collect(),
        channels,
    })
}

/// The report's entries of `stops` of `logs`.
fn stop_reports(
    logs: &[Log],
    stops: &[segment::Stop],
    validation: bool,
    o: &SegmentOptions,
) -> Vec<StopReport> {
    let range = o.joint_range_rad.unwrap_or_default();
    stops
        .iter()
        .map(|st| {
            let c = &st.contact;
            let s = &logs[c.log].samples;
            StopReport {
                log: logs[c.log].source.clone(),
                validation,
                t_s: [s[c.first].t, s[c.last].t],
                joints: c.describe(&range),
                left_out_s: st.left_out_s,
                why: st.why.to_string(),
            }
        })
        .collect()
}

/// Fits `free` to `logs` from `base` (multiple shooting, Levenberg-Marquardt), holding
/// out every `holdout_every`-th segment, and predicts `validation` before and after.
/// `observe` is called after each evaluation and Jacobian (from the calling thread).
pub fn identify(
    base: &PlantParams,
    free: &[Free],
    logs: &[Log],
    validation: &[Log],
    o: &Options,
    observe: &(dyn Fn(Event) + Sync),
) -> Result<Outcome, IdentifyError> {
    let clock = std::time::Instant::now();
    if free.is_empty() {
        return Err(IdentifyError::NoFree);
    }
    for (k, f) in free.iter().enumerate() {
        if free[..k].iter().any(|g| g.path == f.path) {
            return Err(IdentifyError::Duplicate(f.path.clone()));
        }
    }
    let fit_cut = cut(logs, &o.segments);
    let all = fit_cut.segments;
    let (mut fit, mut held): (Vec<Segment>, Vec<Segment>) = (Vec::new(), Vec::new());
    for (i, s) in all.iter().enumerate() {
        if o.holdout_every > 1 && all.len() >= 2 && i % o.holdout_every == o.holdout_every - 1 {
            held.push(*s);
        } else {
            fit.push(*s);
        }
    }
    if fit.is_empty() {
        return Err(IdentifyError::NoSegments {
            min_s: o.segments.min_segment_s,
        });
    }
    let start_values: Vec<f64> = free.iter().map(|f| f.initial).collect();
    let kv: Vec<(&str, f64)> = free.iter().map(|f| (f.path.as_str(), f.initial)).collect();
    let start = excavator_env::params::path::set(base, &kv)?;
    let problem = Problem::new(logs, &fit, &start, free, o.weights, observe)?;
    let m = problem.len();
    let (min, problem) = minimise(problem, o.patience);
    let fitted = problem.params_at(&min.values)?;
    let names: Vec<String> = free.iter().map(|f| f.path.clone()).collect();
    let jac = problem
        .jacobian_values(&min.values)
        .unwrap_or_else(|| nalgebra::DMatrix::zeros(m, free.len()));
    let mut u = report::uncertainty(&jac, &min.values, min.cost_after, o.flat_ratio, &names);
    // Correlated residuals carry less information than as many independent ones: the
    // variance grows by (1 + rho) / (1 - rho) for an AR(1) residual of lag-one
    // correlation rho (the effective sample size; Box, Jenkins & Reinsel, "Time Series
    // Analysis", the variance of the mean of an AR(1) process).
    let rho = problem.autocorrelation();
    let inflation = ((1.0 + rho) / (1.0 - rho)).sqrt();
    for sd in u.std_dev.iter_mut().flatten() {
        *sd *= inflation;
    }
    let mut parameters = Vec::new();
    for (j, f) in free.iter().enumerate() {
        let v = min.values[j];
        let sd = u.std_dev[j];
        let rel = sd.map(|s| if v != 0.0 { s / v.abs() } else { s });
        let at_bound =
            (v - f.lo).abs() < 1e-3 * (f.hi - f.lo) || (f.hi - v).abs() < 1e-3 * (f.hi - f.lo);
        let note = if sd.is_none() {
            format!(
                "in a flat direction (component {:.2}): these logs do not separate it from the parameters listed there",
                u.in_flat[j]
            )
        } else if at_bound {
            "at a bound of the fit: widen the bounds or check the model".to_string()
        } else if rel.unwrap_or(f64::INFINITY) > o.max_rel_std {
            format!(
                "relative uncertainty {:.2} % above {:.2} %",
                100.0 * rel.unwrap_or(f64::INFINITY),
                100.0 * o.max_rel_std
            )
        } else {
            String::new()
        };
        parameters.push(ParamReport {
            path: f.path.clone(),
            unit: f.unit.clone(),
            initial: start_values[j],
            value: v,
            lo: f.lo,
            hi: f.hi,
            std_dev: sd,
            rel_std_dev: rel,
            identifiable: note.is_empty(),
            note,
        });
    }
    // A validation log is predicted free-running, one segment per section from its start
    // (the simulation error a user of the fitted plant sees), not in restarted segments.
    let free_run = SegmentOptions {
        segment_s: f64::INFINITY,
        ..o.segments
    };
    let validation_cut = cut(validation, &free_run);
    let vsegs = validation_cut.segments;
    let validation_errors = if vsegs.is_empty() {
        None
    } else {
        Some([
            errors(validation, &vsegs, base)?,
            errors(validation, &vsegs, &fitted)?,
        ])
    };
    let fit_errors = [errors(logs, &fit, base)?, errors(logs, &fit, &fitted)?];
    let held_errors = if held.is_empty() {
        [Errors::default(); 2]
    } else {
        [errors(logs, &held, base)?, errors(logs, &held, &fitted)?]
    };
    let r = levenberg_marquardt::LeastSquaresProblem::residuals(&problem)
        .unwrap_or_else(|| nalgebra::DVector::zeros(m));
    let gap = (!held.is_empty() && fit_errors[1].rms_angle_deg_all > 0.0)
        .then(|| held_errors[1].rms_angle_deg_all / fit_errors[1].rms_angle_deg_all);
    let mismatch = mismatch::diagnose(
        logs, &fit, &fitted, free, &jac, &r, rho, gap, o.weights, o.screen,
    );
    let plot_seg = held
        .first()
        .or(fit.first())
        .copied()
        .expect("fit is non-empty");
    let plot = plot_data(logs, &plot_seg, base, &fitted)?;
    let report = Report {
        logs: logs.iter().map(|l| l.source.clone()).collect(),
        validation_logs: validation.iter().map(|l| l.source.clone()).collect(),
        parameters,
        singular_value_ratios: u.ratios,
        flat_directions: u.flat,
        segments_fit: fit.len(),
        segments_held_out: held.len(),
        segments_at_rest: all.iter().filter(|s| s.at_rest).count(),
        residuals: m,
        residual_autocorrelation: rho,
        cost: [min.cost_before, min.cost_after],
        evaluations: min.evaluations,
        termination: min.termination,
        fit: fit_errors,
        held_out: held_errors,
        mismatch,
        validation: validation_errors,
        end_stops: (o.segments.end_stops, o.segments.stop_margin_deg),
        stops: stop_reports(logs, &fit_cut.stops, false, &o.segments)
            .into_iter()
            .chain(stop_reports(
                validation,
                &validation_cut.stops,
                true,
                &o.segments,
            ))
            .collect(),
        wall_s: clock.elapsed().as_secs_f64(),
    };
    Ok(Outcome {
        fitted,
        report,
        plot,
    })
}
