//! Running a controller through an episode, and the paper's evaluation grid.

use crate::closed_loop::{ClosedLoop, Residual};
use crate::gains::BaselineConfig;
use crate::{make, Controller, Diagnostics};
use excavator_env::randomize::Randomization;
use excavator_env::task::{Contact, EpisodeMetrics, Scenario, TaskError};
use serde::{Deserialize, Serialize};

/// One time step of a run, for CSV and plots.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SeriesRow {
    /// Time, s.
    pub t: f64,
    /// Tip height above the task line (true), m.
    pub vertical_error_m: f64,
    /// Reference minus true joint angles, deg.
    pub joint_error_deg: [f64; 3],
    /// Applied command.
    pub u: [f64; 3],
    /// Controller diagnostics.
    pub diag: Diagnostics,
}

/// The result of one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunResult {
    /// Controller name.
    pub controller: String,
    /// Scenario name.
    pub scenario: String,
    /// Incline, deg.
    pub incline_deg: f64,
    /// Scraping (true) or free space.
    pub contact: bool,
    /// Episode seed.
    pub seed: u64,
    /// Metrics.
    pub metrics: EpisodeMetrics,
    /// Why the episode terminated early, if it did.
    pub termination: Option<String>,
    // --- The base ---
    /// Largest |pitch| of the base over the run, deg (0 with the base fixed).
    #[serde(default)]
    pub base_pitch_max_deg: f64,
    /// Time series (empty unless requested).
    #[serde(skip)]
    pub series: Vec<SeriesRow>,
}

/// Runs `controller` through one episode of `scenario` with `seed` (the loop of
/// [`ClosedLoop`] with a zero residual, the same code the server's residual mode steps).
pub fn run_episode(
    controller: Box<dyn Controller>,
    scenario: &Scenario,
    seed: u64,
    keep_series: bool,
) -> Result<RunResult, TaskError> {
    let name = controller.name();
    let (mut lp, _) = ClosedLoop::new(
        scenario.clone(),
        seed,
        Some(controller),
        Residual::default(),
    )?;
    let mut series = Vec::new();
    let mut base_pitch_max_deg: f64 = 0.0;
    let termination = loop {
        let s = lp.step(&[0.0; 3])?;
        let res = s.result;
        base_pitch_max_deg = base_pitch_max_deg.max(res.info.base_pitch_deg.abs());
        if keep_series {
            series.push(SeriesRow {
                t: res.info.time_s,
                vertical_error_m: res.info.vertical_error_m,
                joint_error_deg: res.info.joint_error_rad.map(f64::to_degrees),
                u: s.command,
                diag: s.diag,
            });
        }
        if res.terminated || res.truncated {
            break res.info.termination;
        }
    };
    Ok(RunResult {
        controller: name.to_string(),
        scenario: scenario.name.clone(),
        incline_deg: scenario.line.incline_deg,
        contact: matches!(scenario.contact, Contact::Scraping { .. }),
        seed,
        metrics: lp.episode().metrics(),
        termination,
        base_pitch_max_deg,
        series,
    })
}

/// The default grid: TDC, TDCSA-PDSS and TDCSA-ISS at -30, 0, +30 deg in free space, and
/// TDCSA-ISS scraping gravel at the same inclines.
pub fn default_grid() -> Vec<(String, Scenario)> {
    let mut v = Vec::new();
    for c in ["tdc", "tdcsa-pdss", "tdcsa-iss"] {
        for inc in [-30.0, 0.0, 30.0] {
            v.push((c.to_string(), Scenario::free_space(inc)));
        }
    }
    for inc in [-30.0, 0.0, 30.0] {
        v.push(("tdcsa-iss".to_string(), Scenario::gravel(inc)));
    }
    v
}

/// The robustness variations of the baselines' acceptance, applied to `base`: front mass
/// and inertia of every link +20 % and -20 %, a 500 kg payload, bulk modulus -25 % (the
/// edge of the valid range, [`machine_ranges`]). The test and the boundary-layer study use
/// this one set; the tuning never runs it.
pub fn robustness_variants(base: &Scenario) -> Vec<(&'static str, Scenario)> {
    let mut v = Vec::new();
    for (name, f) in [("mass +20 %", 1.2), ("mass -20 %", 0.8)] {
        let mut s = base.clone();
        for l in [
            &mut s.plant.mechanics.boom,
            &mut s.plant.mechanics.arm,
            &mut s.plant.mechanics.bucket,
        ] {
            l.mass_kg *= f;
            l.inertia_kgm2 *= f;
        }
        v.push((name, s));
    }
    let mut s = base.clone();
    s.payload_kg = 500.0;
    v.push(("payload 500 kg", s));
    let mut s = base.clone();
    s.plant.hydraulics.bulk_modulus_pa *= 0.75;
    v.push(("bulk modulus -25 %", s));
    v
}

/// Inclines of the tuning's training lines, deg: between and beside the paper's -30, 0
/// and +30 deg, none of them (the paper's grid is for evaluation only).
pub const TRAINING_INCLINES: [f64; 4] = [-20.0, -10.0, 10.0, 20.0];

/// The randomised machines of `excavator eval --seeds`, the judging preset: each link's
/// mass and inertia +/-20 %, a payload of 0-500 kg, the bulk modulus +/-25 %, each valve's
/// metering areas +/-10 % and each cylinder's friction +/-20 %, drawn from the episode seed
/// ([`Randomization::apply`]). This is the range over which the tuned baselines are valid:
/// the tuning's training machines ([`training_ranges`]) reach a bulk modulus of -30 %, but
/// there no gains of the tuning's grid hold 6 cm on the heavy corners of the machine
/// (`examples/valid_range.rs`; docs/task.md "Baselines and their gains").
pub fn machine_ranges() -> Randomization {
    Randomization {
        bulk_modulus_rel: 0.25,
        ..training_ranges()
    }
}

/// The randomised training machines of the tuning procedure: [`machine_ranges`] with the
/// bulk modulus +/-30 % (wider than the judging preset, so that the tuning sees the edge
/// of the valid range and beyond it).
pub fn training_ranges() -> Randomization {
    Randomization {
        front_mass_rel: 0.2,
        payload_kg: [0.0, 500.0],
        bulk_modulus_rel: 0.3,
        valve_gain_rel: 0.1,
        friction_rel: 0.2,
    }
}

/// The tuning draws its training machines from the episode seeds `TRAINING_SEED_BASE + 1`
/// onwards; `excavator eval --seeds N` judges on seeds `1..=N` and refuses
/// `N > TRAINING_SEED_BASE`, so no machine the tuning saw is judged.
pub const TRAINING_SEED_BASE: u64 = 1000;

/// Randomised training machines per training scenario in the tuning procedure.
pub const TRAINING_MACHINES: u64 = 8;

/// The training scenarios of the tuning procedure (`examples/tune.rs`): free space at
/// [`TRAINING_INCLINES`] and the training cuts of [`cut_sets`] (5 and 15 cm into loose
/// sand and gravel). Nothing of the evaluation ([`default_grid`], [`robustness_variants`],
/// [`held_out`], the validation cuts) is in it: no paper incline, no held-out soil or depth.
pub fn training_scenarios() -> Vec<Scenario> {
    let mut v: Vec<Scenario> = TRAINING_INCLINES
        .iter()
        .map(|&inc| Scenario::free_space(inc))
        .collect();
    v.extend(cut_sets().training);
    v
}

/// The tuning's runs: every [`training_scenarios`] entry once with the nominal machine
/// (seed 0, no randomisation) and on `machines` randomised machines ([`training_ranges`],
/// seeds `TRAINING_SEED_BASE + 1 ..= TRAINING_SEED_BASE + machines`).
pub fn training_runs(machines: u64) -> Vec<(Scenario, u64)> {
    let mut v = Vec::new();
    for base in training_scenarios() {
        v.push((base.clone(), 0));
        for k in 1..=machines {
            let mut s = base.clone();
            s.randomization = training_ranges();
            v.push((s, TRAINING_SEED_BASE + k));
        }
    }
    v
}

/// Held-out scenarios beyond the paper's grid, none seen by the tuning: inclines the
/// training did not use (-45, -40, +40, +45 deg in free space; gravel at -15 and +15 deg),
/// the held-out cuts ([`cut_sets`]),
/// an 800 kg payload at the paper's inclines, and another machine: the paper's own
/// circuit (Fig. 18) at the paper's inclines.
pub fn held_out() -> Vec<(&'static str, Scenario)> {
    let mut v = Vec::new();
    for inc in [-45.0, -40.0, 40.0, 45.0] {
        v.push(("incline", Scenario::free_space(inc)));
    }
    for inc in [-15.0, 15.0] {
        v.push(("gravel incline", Scenario::gravel(inc)));
    }
    for s in cut_sets().held_out {
        v.push(("cut", s));
    }
    for inc in [-30.0, 0.0, 30.0] {
        let mut s = Scenario::free_space(inc);
        s.payload_kg = 800.0;
        v.push(("payload 800 kg", s));
        let mut s = Scenario::free_space(inc);
        s.plant.hydraulics.circuit = excavator_env::params::CircuitVariant::Paper;
        v.push(("paper circuit", s));
    }
    v
}

/// The cut scenarios ([`Scenario::cut`]) split into the three sets: training
/// (5 and 15 cm into loose sand and gravel), validation (5 and 15 cm into dense sandy
/// gravel and clay) and held-out (10 cm into every soil, and a second pass at 10 cm over
/// the gravel's first). No cut is in two sets. The tuning ([`training_scenarios`]) uses
/// the training cuts.
pub fn cut_sets() -> CutSets {
    let cut = |soil: &str, d: f64| Scenario::cut(soil, d).expect("a soil preset");
    let mut sets = CutSets::default();
    for soil in ["loose-sand", "gravel"] {
        sets.training.extend([cut(soil, 0.05), cut(soil, 0.15)]);
    }
    for soil in ["dense-sandy-gravel", "clay"] {
        sets.validation.extend([cut(soil, 0.05), cut(soil, 0.15)]);
    }
    for soil in excavator_env::params::SoilParams::PRESETS {
        sets.held_out.push(cut(soil, 0.10));
    }
    sets.held_out
        .push(Scenario::second_pass("gravel", 0.10).expect("a soil preset"));
    sets
}

/// The cut scenarios in their sets ([`cut_sets`]).
#[derive(Debug, Clone, Default)]
pub struct CutSets {
    /// For tuning.
    pub training: Vec<Scenario>,
    /// For choosing among tuned candidates.
    pub validation: Vec<Scenario>,
    /// For judging only.
    pub held_out: Vec<Scenario>,
}

/// Runs a controller by name on a scenario.
pub fn run_named(
    name: &str,
    cfg: &BaselineConfig,
    scenario: &Scenario,
    seed: u64,
    keep_series: bool,
) -> Result<RunResult, String> {
    let c =
        make(name, cfg, scenario.plant.integrator.control_period_s).map_err(|e| e.to_string())?;
    run_episode(c, scenario, seed, keep_series).map_err(|e| e.to_string())
}
