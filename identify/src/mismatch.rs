//! Is the fit's residual what the sensors explain, and if not, which of the parameters
//! held fixed could explain the rest (a model mismatch the free parameters cannot absorb).
//!
//! Two tests of the residual at the fit: its size against the sensors' own figures (the
//! residuals are weighted by the sensors' standard deviations, [`crate::fit::Weights`], so
//! a residual the sensors explain has a reduced chi-square `2 cost / (m - n)` near 1), and
//! its whiteness (the lag-one autocorrelation, [`crate::fit::Problem::autocorrelation`]);
//! and the gap between the held-out segments' error and the fit's. A structured residual
//! is then screened: for each parameter of a candidate list that the fit held fixed, the
//! cost a Gauss-Newton step freeing it alone beside the fitted ones would remove,
//! `(J_c'^T r)^2 / (2 |J_c'|^2)` with `J_c'` its Jacobian column projected off the free
//! parameters' columns (Seber & Wild, "Nonlinear Regression", the added-variable form of
//! a linearised extra-sum-of-squares test), as a fraction of the cost.

use crate::fit::{Event, Problem, Weights};
use crate::free::Free;
use crate::log::Log;
use crate::segment::Segment;
use excavator_env::PlantParams;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// Parameters screened by default: the plant's estimated parameters a fit commonly holds
/// fixed (the pilot chain's time constant and hysteresis, the oil's stiffness, the pumps'
/// response, the cylinders' friction, the valves' areas and dead band).
pub const DEFAULT_SCREEN: [&str; 14] = [
    "pilot.eppr_time_constant_s",
    "pilot.eppr_hysteresis",
    "pilot.spool_hysteresis",
    "hydraulics.bulk_modulus_pa",
    "hydraulics.pump_time_constant_s",
    "actuators.boom.coulomb_friction_n",
    "actuators.arm.coulomb_friction_n",
    "actuators.bucket.coulomb_friction_n",
    "hydraulics.valves.boom.meter_in_area_m2",
    "hydraulics.valves.arm.meter_in_area_m2",
    "hydraulics.valves.bucket.meter_in_area_m2",
    "hydraulics.valves.boom.overlap",
    "hydraulics.valves.arm.overlap",
    "hydraulics.valves.bucket.overlap",
];

/// A reduced chi-square above this says the residual is larger than the sensors explain,
/// 1 (estimated: for the 10^4-10^5 residuals of a minute-long log the statistic of pure
/// sensor noise lies within a few per cent of 1; 2 leaves room for the quantisation's
/// departure from a uniform error).
pub const MAX_REDUCED_CHI2: f64 = 2.0;
/// A lag-one autocorrelation above this says the residual is not white, 1 (estimated:
/// quantisation of a slowly moving angle correlates neighbouring 50 ms residuals a little;
/// a model error makes them alike).
pub const MAX_AUTOCORRELATION: f64 = 0.5;
/// Held-out over fit RMS angle error above this says the fit does not carry over, 1
/// (estimated).
pub const MAX_HELD_OUT_GAP: f64 = 1.5;

/// One parameter held fixed, screened.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Candidate {
    /// Parameter path.
    pub path: String,
    /// The fraction of the fit's cost a Gauss-Newton step freeing it would remove, 1.
    pub cost_fraction: f64,
    /// That step relative to the parameter's value, 1.
    pub relative_step: f64,
}

/// What the residual at the fit says about the model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Mismatch {
    /// `2 cost / (m - n)` of the weighted residuals at the fit, 1 (1: the sensors explain
    /// them).
    pub reduced_chi2: f64,
    /// Lag-one autocorrelation of the residuals at the fit, 1.
    pub autocorrelation: f64,
    /// Held-out over fit RMS angle error after the fit, 1 (`null` without held-out
    /// segments).
    pub held_out_gap: Option<f64>,
    /// Whether the residual is structured (any of the three above its bound).
    pub structured: bool,
    /// Which tests say so, or that none does.
    pub why: String,
    /// The parameters screened, most explaining first (empty when not structured).
    pub candidates: Vec<Candidate>,
    /// Screened paths that could not be (not in these parameters, zero, or free already).
    pub skipped: Vec<String>,
}

/// The residual tests and, when it is structured, the screen of `screen` (paths) on the
/// fit segments `segs` of `logs` at the fitted parameters `fitted`, whose free ones are
/// `free` with Jacobian `jac` and residual `r` (weighted) there.
#[allow(clippy::too_many_arguments)]
pub fn diagnose(
    logs: &[Log],
    segs: &[Segment],
    fitted: &PlantParams,
    free: &[Free],
    jac: &DMatrix<f64>,
    r: &DVector<f64>,
    autocorrelation: f64,
    held_out_gap: Option<f64>,
    weights: Weights,
    screen: &[&str],
) -> Mismatch {
    let (m, n) = (r.len(), free.len());
    let reduced_chi2 = if m > n {
        r.norm_squared() / (m - n) as f64
    } else {
        f64::INFINITY
    };
    let mut reasons = Vec::new();
    if reduced_chi2 > MAX_REDUCED_CHI2 {
        reasons.push(format!(
            "the residual's variance is {reduced_chi2:.1} times the sensors' (reduced chi-square > {MAX_REDUCED_CHI2})"
        ));
    }
    if autocorrelation > MAX_AUTOCORRELATION {
        reasons.push(format!(
            "it is not white (lag-one autocorrelation {autocorrelation:.2} > {MAX_AUTOCORRELATION})"
        ));
    }
    if let Some(g) = held_out_gap.filter(|g| *g > MAX_HELD_OUT_GAP) {
        reasons.push(format!(
            "the held-out error is {g:.2}x the fit's (> {MAX_HELD_OUT_GAP})"
        ));
    }
    let structured = !reasons.is_empty();
    let why = if structured {
        format!(
            "model mismatch likely: {}; the candidates below could explain it",
            reasons.join(", ")
        )
    } else {
        format!("the residual is what the sensors explain (reduced chi-square {reduced_chi2:.2}, autocorrelation {autocorrelation:.2})")
    };
    let mut skipped = Vec::new();
    let mut cands = Vec::new();
    if structured {
        for p in screen {
            let canonical =
                excavator_env::params::path::canonical(p).unwrap_or_else(|_| p.to_string());
            if free.iter().any(|f| f.path == canonical) {
                continue;
            }
            match Free::parse(p, fitted) {
                Ok(f) => cands.push(f),
                Err(_) => skipped.push(p.to_string()),
            }
        }
    }
    let mut candidates = Vec::new();
    if !cands.is_empty() {
        let quiet = |_: Event| {};
        let screened = Problem::new(logs, segs, fitted, &cands, weights, &quiet)
            .ok()
            .and_then(|p| p.jacobian_values(&p.values()));
        let cost = 0.5 * r.norm_squared();
        // The free columns' projector, through their normal equations.
        let jtj_inv = (jac.transpose() * jac).try_inverse();
        match (screened, jtj_inv) {
            (Some(jc), Some(inv)) if cost > 0.0 => {
                for (k, f) in cands.iter().enumerate() {
                    let c = jc.column(k).into_owned();
                    let proj = &c - jac * (&inv * (jac.transpose() * &c));
                    let nn = proj.norm_squared();
                    if nn <= 0.0 || !nn.is_finite() {
                        skipped.push(f.path.clone());
                        continue;
                    }
                    let g = proj.dot(r);
                    let reduction = 0.5 * g * g / nn;
                    let step = -g / nn;
                    candidates.push(Candidate {
                        path: f.path.clone(),
                        cost_fraction: (reduction / cost).min(1.0),
                        relative_step: if f.initial != 0.0 {
                            step / f.initial.abs()
                        } else {
                            step
                        },
                    });
                }
            }
            _ => skipped.extend(cands.iter().map(|f| f.path.clone())),
        }
        candidates.sort_by(|a, b| b.cost_fraction.total_cmp(&a.cost_fraction));
    }
    Mismatch {
        reduced_chi2,
        autocorrelation,
        held_out_gap,
        structured,
        why,
        candidates,
        skipped,
    }
}

impl Mismatch {
    /// The diagnosis as Markdown.
    pub fn to_markdown(&self) -> String {
        let mut s = format!("\n**Residual.** {}.\n", self.why);
        if !self.candidates.is_empty() {
            s.push_str("\n| held fixed | share of the cost a fit freeing it would remove | its step |\n|---|---|---|\n");
            for c in &self.candidates {
                s.push_str(&format!(
                    "| `{}` | {:.1} % | {:+.1} % |\n",
                    c.path,
                    100.0 * c.cost_fraction,
                    100.0 * c.relative_step
                ));
            }
        }
        if !self.skipped.is_empty() {
            s.push_str(&format!("\nNot screened: {}.\n", self.skipped.join(", ")));
        }
        s
    }
}
