//! The fit's report (JSON and Markdown) and the uncertainty analysis it carries.

use nalgebra::{DMatrix, SymmetricEigen};
use serde::{Deserialize, Serialize};

/// One fitted parameter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamReport {
    /// Parameter path (as validation messages write it).
    pub path: String,
    /// Unit of the field.
    pub unit: String,
    /// Value in the base parameters (the start of the fit).
    pub initial: f64,
    /// Fitted value.
    pub value: f64,
    /// Lower bound of the fit.
    pub lo: f64,
    /// Upper bound of the fit.
    pub hi: f64,
    /// Standard uncertainty (one standard deviation) from the Gauss-Newton covariance
    /// `s^2 (J^T J)^-1`, in the field's unit; `null` where the direction is flat.
    pub std_dev: Option<f64>,
    /// `std_dev / |value|`, 1.
    pub rel_std_dev: Option<f64>,
    /// Whether these logs determine the parameter: relative uncertainty at most the
    /// threshold, not in a flat direction, not at a bound.
    pub identifiable: bool,
    /// Why not, where not.
    pub note: String,
}

/// Prediction errors of a parameter set on a set of segments.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Errors {
    /// RMS joint-angle error per joint (boom, arm, bucket), deg.
    pub rms_angle_deg: [f64; 3],
    /// RMS over the three joints, deg.
    pub rms_angle_deg_all: f64,
    /// RMS pressure error over the logged pressure samples, bar; `null` where none.
    pub rms_pressure_bar: Option<f64>,
    /// Segments.
    pub segments: usize,
    /// Logged time in them, s.
    pub seconds: f64,
}

/// A direction of the parameter space these logs do not determine: the relative
/// parameter changes (components above 0.1 in magnitude) along an eigenvector of `J^T J`
/// whose singular value is below the flatness ratio of the largest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FlatDirection {
    /// Singular value over the largest, 1.
    pub ratio: f64,
    /// `(path, component)` of the unit direction in relative coordinates.
    pub components: Vec<(String, f64)>,
}

/// An end-stop contact of a log and what the fit did with it ([`crate::stops`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StopReport {
    /// The log.
    pub log: String,
    /// Whether the log is a validation log (else a log fitted).
    pub validation: bool,
    /// Time of the contact's first and last rows, s.
    pub t_s: [f64; 2],
    /// The joints at their stops, and how far past them the log went.
    pub joints: String,
    /// The span of the log around it that no segment covers, s (`null`: the segments
    /// run through the contact, fitted with the plant's end-stop model).
    pub left_out_s: Option<[f64; 2]>,
    /// What was done with it, and why.
    pub why: String,
}

/// The report of one identification.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// The logs fitted.
    pub logs: Vec<String>,
    /// Logs only predicted (fully held out).
    pub validation_logs: Vec<String>,
    /// The free parameters.
    pub parameters: Vec<ParamReport>,
    /// Singular values of the Jacobian in relative coordinates, over the largest,
    /// descending.
    pub singular_value_ratios: Vec<f64>,
    /// Flat directions.
    pub flat_directions: Vec<FlatDirection>,
    /// Segments fitted.
    pub segments_fit: usize,
    /// Segments held out of the fit (every k-th).
    pub segments_held_out: usize,
    /// Segments (fitted or held out) that start at a rest point (the others start from
    /// an estimated state: logged angles and pressures, differenced rates, spools at
    /// neutral).
    pub segments_at_rest: usize,
    /// Weighted residuals in the fit.
    pub residuals: usize,
    /// Lag-one autocorrelation of the residuals at the fit; the standard deviations are
    /// scaled by `sqrt((1 + rho) / (1 - rho))` for it.
    pub residual_autocorrelation: f64,
    /// Half the sum of squared weighted residuals, before and after.
    pub cost: [f64; 2],
    /// Residual evaluations of the optimiser.
    pub evaluations: usize,
    /// Why the optimiser stopped.
    pub termination: String,
    /// Errors on the fit segments with the base and with the fitted parameters.
    pub fit: [Errors; 2],
    /// Errors on the held-out segments, before and after.
    pub held_out: [Errors; 2],
    /// Errors on the validation logs, before and after (where given).
    pub validation: Option<[Errors; 2]>,
    /// Whether the residual at the fit is what the sensors explain, and the parameters
    /// held fixed that could explain the rest ([`crate::mismatch`]).
    pub mismatch: crate::mismatch::Mismatch,
    /// What the fit does at the end stops (`leave-out` or `fit`), and the margin within
    /// which a joint is at its stop, deg.
    pub end_stops: (crate::stops::EndStops, f64),
    /// The logs' end-stop contacts, fitted and validation logs', in order.
    pub stops: Vec<StopReport>,
    /// Wall-clock time of the identification, s.
    pub wall_s: f64,
}

/// What [`uncertainty`] finds.
pub struct Uncertainty {
    /// Standard deviation per parameter, in its unit (`None`: flat).
    pub std_dev: Vec<Option<f64>>,
    /// Singular value ratios, descending.
    pub ratios: Vec<f64>,
    /// Flat directions.
    pub flat: Vec<FlatDirection>,
    /// Per parameter, the largest magnitude it has in a flat direction (0 if none).
    pub in_flat: Vec<f64>,
}

/// The uncertainty of a least-squares fit from its Jacobian `jac` (residuals by
/// parameter values) at `values` with `2 cost` the sum of squares over `m` residuals: the
/// covariance `s^2 (J^T J)^-1`, `s^2 = SSR / (m - n)`, taken through the eigenvectors of
/// `J_r^T J_r` with `J_r = J diag(values)` (relative coordinates, so the flatness test
/// does not depend on units). An eigenvalue below `flat_ratio^2` of the largest is a flat
/// direction: its parameters get no uncertainty (`None`).
pub fn uncertainty(
    jac: &DMatrix<f64>,
    values: &[f64],
    cost: f64,
    flat_ratio: f64,
    names: &[String],
) -> Uncertainty {
    let n = values.len();
    let m = jac.nrows();
    let scale: Vec<f64> = values
        .iter()
        .map(|v| if *v == 0.0 { 1.0 } else { v.abs() })
        .collect();
    let mut jr = jac.clone();
    for (c, s) in scale.iter().enumerate() {
        jr.column_mut(c).scale_mut(*s);
    }
    let jtj = jr.transpose() * &jr;
    let eig = SymmetricEigen::new(jtj);
    let lmax = eig.eigenvalues.iter().copied().fold(0.0, f64::max);
    let s2 = if m > n {
        2.0 * cost / (m - n) as f64
    } else {
        f64::INFINITY
    };
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|a, b| eig.eigenvalues[*b].total_cmp(&eig.eigenvalues[*a]));
    let mut ratios = Vec::new();
    let mut flat = Vec::new();
    let mut in_flat = vec![0.0f64; n];
    let mut var_rel = vec![0.0; n];
    let mut flat_hit = vec![false; n];
    for &i in &order {
        let l = eig.eigenvalues[i].max(0.0);
        let ratio = if lmax > 0.0 { (l / lmax).sqrt() } else { 0.0 };
        ratios.push(ratio);
        let v = eig.eigenvectors.column(i);
        if ratio < flat_ratio {
            let mut comps = Vec::new();
            for j in 0..n {
                if v[j].abs() > 0.1 {
                    comps.push((names[j].clone(), v[j]));
                }
                if v[j].abs() > 0.3 {
                    flat_hit[j] = true;
                }
                in_flat[j] = in_flat[j].max(v[j].abs());
            }
            flat.push(FlatDirection {
                ratio,
                components: comps,
            });
        } else {
            for j in 0..n {
                var_rel[j] += v[j] * v[j] / l;
            }
        }
    }
    let std_dev = (0..n)
        .map(|j| {
            if flat_hit[j] || !s2.is_finite() {
                None
            } else {
                Some((s2 * var_rel[j]).sqrt() * scale[j])
            }
        })
        .collect();
    Uncertainty {
        std_dev,
        ratios,
        flat,
        in_flat,
    }
}

fn g(v: f64) -> String {
    if v == 0.0 || (1e-3..1e5).contains(&v.abs()) {
        format!("{v:.4}")
    } else {
        format!("{v:.4e}")
    }
}

fn errors_row(name: &str, e: &[Errors; 2]) -> String {
    let p = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.2}"));
    format!(
        "| {name} | {} | {:.1} | {:.4} / {:.4} / {:.4} | {:.4} / {:.4} / {:.4} | {:.4} -> {:.4} | {} -> {} |\n",
        e[0].segments,
        e[0].seconds,
        e[0].rms_angle_deg[0],
        e[0].rms_angle_deg[1],
        e[0].rms_angle_deg[2],
        e[1].rms_angle_deg[0],
        e[1].rms_angle_deg[1],
        e[1].rms_angle_deg[2],
        e[0].rms_angle_deg_all,
        e[1].rms_angle_deg_all,
        p(e[0].rms_pressure_bar),
        p(e[1].rms_pressure_bar),
    )
}

impl Report {
    /// The report as Markdown: the parameters' table, the flat directions, the errors.
    pub fn to_markdown(&self) -> String {
        let mut s = String::from("# Identification report\n\n");
        s.push_str(&format!("Logs fitted: {}\n\n", self.logs.join(", ")));
        if !self.validation_logs.is_empty() {
            s.push_str(&format!(
                "Validation logs: {}\n\n",
                self.validation_logs.join(", ")
            ));
        }
        s.push_str(&format!(
            "{} segments fitted, {} held out, {} of them starting at rest; {} residuals (lag-one autocorrelation {:.2}); cost {} -> {} in {} evaluations ({}); {:.1} s.\n\n",
            self.segments_fit,
            self.segments_held_out,
            self.segments_at_rest,
            self.residuals,
            self.residual_autocorrelation,
            g(self.cost[0]),
            g(self.cost[1]),
            self.evaluations,
            self.termination,
            self.wall_s
        ));
        s.push_str("| parameter | unit | initial | fitted | bounds | std. dev. | rel. | identifiable |\n|---|---|---|---|---|---|---|---|\n");
        for p in &self.parameters {
            s.push_str(&format!(
                "| `{}` | {} | {} | {} | [{}, {}] | {} | {} | {} |\n",
                p.path,
                p.unit,
                g(p.initial),
                g(p.value),
                g(p.lo),
                g(p.hi),
                p.std_dev.map_or("flat".into(), g),
                p.rel_std_dev
                    .map_or("-".into(), |r| format!("{:.2} %", 100.0 * r)),
                if p.identifiable {
                    "yes".to_string()
                } else {
                    format!("**no**: {}", p.note)
                },
            ));
        }
        s.push_str(&format!(
            "\nSingular values over the largest: {}\n",
            self.singular_value_ratios
                .iter()
                .map(|r| format!("{r:.2e}"))
                .collect::<Vec<_>>()
                .join(", ")
        ));
        for d in &self.flat_directions {
            s.push_str(&format!(
                "\nFlat direction (ratio {:.1e}): {}\n",
                d.ratio,
                d.components
                    .iter()
                    .map(|(p, c)| format!("{c:+.2} `{p}`"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        }
        s.push_str("\n| segments | n | s | RMS before (boom / arm / bucket), deg | after, deg | all, deg | pressure, bar |\n|---|---|---|---|---|---|---|\n");
        s.push_str(&errors_row("fit", &self.fit));
        s.push_str(&errors_row("held out", &self.held_out));
        if let Some(v) = &self.validation {
            s.push_str(&errors_row("validation", v));
        }
        s.push_str(&self.mismatch.to_markdown());
        s.push_str(&self.stops_markdown());
        s
    }

    /// The end-stop contacts' section of [`Report::to_markdown`].
    fn stops_markdown(&self) -> String {
        let (how, margin) = self.end_stops;
        let within = format!("a joint within {margin} deg of an end of its range");
        if self.stops.is_empty() {
            return format!("\nEnd stops: none ({within}).\n");
        }
        let n = self.stops.len();
        let left: f64 = self
            .stops
            .iter()
            .filter_map(|c| c.left_out_s.map(|[a, b]| b - a))
            .sum();
        let mut s = match how {
            crate::stops::EndStops::LeaveOut => format!(
                "\nEnd stops: {n} contacts ({within}), left out of the segments: {left:.1} s of \
                 log in no segment; each log restarts at the first rest point after a contact, \
                 but a section that works soil runs whole (`--end-stops fit` fits through them \
                 all with the plant's end-stop model).\n\n"
            ),
            crate::stops::EndStops::Fit => format!(
                "\nEnd stops: {n} contacts ({within}), fitted through with the plant's end-stop \
                 model (`actuators.end_stop_*`).\n\n"
            ),
        };
        s.push_str("| log | t, s | at its stop | left out, s | why |\n|---|---|---|---|---|\n");
        for c in &self.stops {
            s.push_str(&format!(
                "| {}{} | {:.2}-{:.2} | {} | {} | {} |\n",
                c.log,
                if c.validation { " (validation)" } else { "" },
                c.t_s[0],
                c.t_s[1],
                c.joints,
                c.left_out_s
                    .map_or("-".to_string(), |[a, b]| format!("{a:.2}-{b:.2}")),
                c.why
            ));
        }
        s
    }
}
